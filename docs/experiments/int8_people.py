"""The person detector in int8 (onnxruntime static quantization, QDQ, per channel) against f32:
accuracy on the people test set, batch-1 speed; writes both ONNX models to runs/int8/ for
int8_pipeline.py. A developer's aid (thirtieth session, docs/benchmarks.md):

    groundstation dataset people --out data/people-calib --frames 400 --seed 41
    groundstation dataset people --out data/people-test9 --maps maps/ring.yaml \
        data/maps/unseen99.yaml data/maps/unseen77.yaml --frames 1800 --seed 9
    python docs/experiments/int8_people.py [MinMax|Entropy|Percentile]
"""
import os, sys, time, numpy as np, cv2, onnxruntime as ort, torch
from onnxruntime.quantization import quantize_static, QuantFormat, QuantType, CalibrationDataReader, CalibrationMethod
from groundstation.perception import checkpoint, runtime
from groundstation.perception.people import LearnedDetector
from groundstation.perception.people_net import HEIGHT, WIDTH
from groundstation.training.people_data import PeopleFrames
from groundstation.evaluation.people import score_detector

model, ck = checkpoint.load("models/people.pt", expect="people")
os.makedirs("runs/int8", exist_ok=True)
f32 = "runs/int8/people_f32.onnx"; i8 = "runs/int8/people_int8.onnx"
open(f32, "wb").write(runtime._onnx_bytes(model.eval(), (torch.zeros(1, 3, HEIGHT, WIDTH),)))
calib = PeopleFrames("data/people-calib")

class Reader(CalibrationDataReader):
    def __init__(self):
        self.it = iter([{"x0": cv2.dnn.blobFromImage(im, 1/255.0, swapRB=True)} for im in calib.images[:300]])
    def get_next(self):
        return next(self.it, None)
method = getattr(CalibrationMethod, sys.argv[1] if len(sys.argv) > 1 else "MinMax")
quantize_static(f32, i8, Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, calibrate_method=method)

def session(path):
    o = ort.SessionOptions(); o.intra_op_num_threads = 1; o.inter_op_num_threads = 1
    o.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    s = ort.InferenceSession(path, o, providers=["CPUExecutionProvider"])
    return lambda frame: s.run(None, {"x0": cv2.dnn.blobFromImage(frame, 1/255.0, swapRB=True)})[0]

test = PeopleFrames("data/people-test9")
for name, path in (("f32", f32), ("int8", i8)):
    det = LearnedDetector("models/people.pt", backend="onnx")
    det._run = session(path)
    r = score_detector(det, test)
    im = np.ascontiguousarray(test.images[0]); run = det._run
    best = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(200): run(im)
        best.append((time.perf_counter() - t0) / 200 * 1000)
    print(name, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items() if not isinstance(v, (dict, list))}, "ms best/median", round(min(best), 2), round(sorted(best)[2], 2), flush=True)
