"""Write the shipped YuNet model with a free input size (``app/assets/models/yunet_s.onnx``).

The published ``yunet_s_640_640.onnx`` declares a fixed 1×3×640×640 input. OpenCV's
``FaceDetectorYN`` re-infers the shapes for each input size, but ONNX Runtime holds a model to what
it declares. The graph itself is size-free (its reshapes use -1, its upsamplings scales), so only
the declared shapes change: the input's height and width become named dimensions and the outputs'
shapes, and any inferred intermediate ones, are dropped. The weights are untouched (checked below).

    python scripts/yunet_dynamic.py ../shared/models/yunet/yunet_s_640_640.onnx app/assets/models/yunet_s.onnx

Needs the ``onnx`` package (not a dependency of groupmood: the converted file is what ships).
"""

from __future__ import annotations

import sys
from pathlib import Path

import onnx
from onnx import numpy_helper


def free_input_size(model: onnx.ModelProto) -> onnx.ModelProto:
    graph = model.graph
    (image,) = graph.input
    dims = image.type.tensor_type.shape.dim
    dims[2].ClearField("dim_value")
    dims[2].dim_param = "height"
    dims[3].ClearField("dim_value")
    dims[3].dim_param = "width"
    for out in graph.output:
        shape = out.type.tensor_type.shape
        for i, dim in enumerate(shape.dim):
            if i == 1:  # anchors: depends on the input size
                dim.ClearField("dim_value")
                dim.dim_param = f"{out.name}_anchors"
    del graph.value_info[:]
    return model


def main(src: str, dst: str) -> None:
    before = onnx.load(src)
    weights = {i.name: numpy_helper.to_array(i).tobytes() for i in before.graph.initializer}
    after = free_input_size(onnx.load(src))
    onnx.checker.check_model(after)
    assert {i.name: numpy_helper.to_array(i).tobytes() for i in after.graph.initializer} == weights
    Path(dst).write_bytes(after.SerializeToString())
    print(f"wrote {dst} ({Path(dst).stat().st_size} bytes)")


if __name__ == "__main__":
    main(*sys.argv[1:3])
