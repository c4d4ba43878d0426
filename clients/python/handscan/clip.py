"""A simulated clip (``handscan sim generate``, docs/sim.md) opened from Python.

    clip = handscan.open_clip("/tmp/clip")
    clip.poses, clip.cameras           # number of poses, camera names (cam_00, ...)
    img = clip.frame(3, "cam_07")      # the rendered view: H x W uint8 (BayerRG8) or H x W x 3
    rig = clip.rig()                   # rig.yaml: {"cameras": [{name, role, width, height,
                                       #   K, dist, R, t (numpy)}], "projector": {...}}
    z = clip.depth(3, "cam_01")        # scanner cameras: float32 H x W, mm, NaN = no surface

frame() needs Pillow (python3-pil), rig() PyYAML (python3-yaml); both are imported only there.
"""

import os
import re

import numpy as np


class Clip:
    def __init__(self, path):
        self.path = os.path.abspath(os.fspath(path))
        frames = os.path.join(self.path, "frames")
        if not os.path.isdir(frames):
            raise ValueError("%s: not a clip (no frames/ folder)" % self.path)
        poses = sorted(d for d in os.listdir(frames) if re.fullmatch(r"pose_\d{4}", d))
        if not poses:
            raise ValueError("%s: clip has no poses" % frames)
        self.poses = len(poses)
        self.cameras = sorted(f[:-4] for f in os.listdir(os.path.join(frames, poses[0]))
                              if f.endswith(".png") and not f.endswith("_unlit.png"))

    def frame_path(self, pose, camera, unlit=False):
        return os.path.join(self.path, "frames", "pose_%04d" % pose,
                            "%s%s.png" % (camera, "_unlit" if unlit else ""))

    def frame(self, pose, camera, unlit=False):
        """The view as the sim cameras serve it: BayerRG8 H x W (R at (0, 0)) or RGB8 H x W x 3."""
        from PIL import Image
        with Image.open(self.frame_path(pose, camera, unlit)) as im:
            if im.mode not in ("L", "RGB"):
                raise ValueError("%s: expected an 8-bit grey or RGB PNG (got mode %s)"
                                 % (im.filename, im.mode))
            return np.asarray(im)

    def depth(self, pose, camera):
        return np.load(os.path.join(self.path, "truth", "depth", "pose_%04d" % pose,
                                    camera + ".npy"))

    def rig(self):
        """rig.yaml (cv::FileStorage YAML) as plain data; opencv-matrix nodes become arrays."""
        return read_opencv_yaml(os.path.join(self.path, "rig.yaml"))


def read_opencv_yaml(path):
    """A cv::FileStorage YAML file as dicts and lists, !!opencv-matrix nodes as numpy arrays."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def matrix(loader, node):
        m = loader.construct_mapping(node, deep=True)
        dtype = {"u": np.uint8, "c": np.int8, "w": np.uint16, "s": np.int16, "i": np.int32,
                 "f": np.float32, "d": np.float64}[m.get("dt", "d")]
        return np.array(m["data"], dtype=dtype).reshape(m["rows"], m["cols"])

    Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", matrix)
    with open(path) as f:
        text = f.read()
    if text.startswith("%YAML:"):  # OpenCV's directive is not valid YAML 1.1
        text = text.split("\n", 1)[1]
    return yaml.load(text, Loader=Loader)
