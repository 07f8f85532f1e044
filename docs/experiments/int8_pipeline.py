"""`bench pipeline`'s in-process flight with the person detector swapped for the ONNX model
int8_people.py wrote (argv[1] = int8|f32); prints the latency figures. Alternate the two:

    MUJOCO_GL=egl python docs/experiments/int8_pipeline.py int8   # then f32, int8, f32
"""
import sys, cv2, onnxruntime as ort
from groundstation.perception import people as P
which = sys.argv[1]
path = {"int8": "runs/int8/people_int8.onnx", "f32": "runs/int8/people_f32.onnx"}[which]
init = P.LearnedDetector.__init__
def patched(self, *a, **k):
    init(self, *a, **k)
    o = ort.SessionOptions(); o.intra_op_num_threads = 1; o.inter_op_num_threads = 1
    o.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    s = ort.InferenceSession(path, o, providers=["CPUExecutionProvider"])
    self._run = lambda frame: s.run(None, {"x0": cv2.dnn.blobFromImage(frame, 1/255.0, swapRB=True)})[0]
P.LearnedDetector.__init__ = patched
from groundstation.bench import pipeline
if __name__ == "__main__":  # (the apart run's spawned child would import this file again)
    r = pipeline.run_in_process()
    print(which, {k: round(v, 1) for k, v in r.items()
                  if k.startswith(("latency", "gap")) and isinstance(v, float)}, flush=True)
