"""`groundstation doctor`: each check says ok, note or FAIL with the fix; a broken part fails
its checks and the exit code, and the other checks still run."""
import json

from groundstation import cli, doctor


def test_doctor_finds_this_machine_ready_for_dry_runs(capsys):
    assert cli.main(["doctor", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.splitlines()[-1])
    levels = {c["name"]: c["level"] for c in report["checks"]}
    assert report["ok"] and list(levels) == ["python", "packages", "models", "obstacle network",
                                             "person detector", "opencv", "simulator",
                                             "crazyradio", "cameras"]
    needed = ("python", "packages", "models", "obstacle network", "person detector", "opencv",
              "simulator")
    assert all(levels[n] == "ok" for n in needed), report
    assert levels["crazyradio"] in ("ok", "note") and levels["cameras"] in ("ok", "note")
    texts = {c["name"]: c["text"] for c in report["checks"]}
    assert "frames/s batch-1 on" in texts["obstacle network"]
    assert "dry runs work" in texts["simulator"]


def test_a_broken_model_fails_with_the_fix_and_the_other_checks_still_run(tmp_path, monkeypatch,
                                                                         capsys):
    for name, _ in doctor.SHIPPED:
        (tmp_path / name).write_bytes(b"not a model")
    monkeypatch.setattr(doctor, "MODELS", tmp_path)

    def broken():
        raise RuntimeError("the GPU caught fire")

    monkeypatch.setattr(doctor, "CHECKS", (doctor.python, doctor.models, broken, doctor.opencv))
    found = doctor.run()
    assert [(f.name, f.level) for f in found] == [("python", "ok"), ("models", "fail"),
                                                 ("broken", "fail"), ("opencv", "ok")]
    assert "nsidora.pt" in found[1].text and "git checkout models/" in found[1].text
    assert found[2].text == "RuntimeError: the GPU caught fire"
    assert cli.main(["doctor"]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[2].startswith("  FAIL  models: ") and out[-1] == "2 ok, 0 notes, 2 failed"


def test_without_libusb_scan_and_doctor_name_the_missing_library(monkeypatch, capsys):
    from groundstation import drone
    monkeypatch.setattr(drone, "usb_backend", lambda: None)
    monkeypatch.setattr(drone, "scan", lambda address=None: ([], False))
    assert cli.main(["scan"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "no Crazyradio can be seen: pyusb finds no libusb: install libusb-1.0" in err
    found = doctor.crazyradio()
    assert found.level == "note" and "install libusb-1.0" in found.text
