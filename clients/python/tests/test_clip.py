"""handscan.open_clip on clips written by hand: rig.yaml as cv::FileStorage writes it
(core/calibration.cpp saveRig), the PNG frames and the depth maps, then each of them
damaged. A damaged file raises ValueError naming the file and the field, a missing one
FileNotFoundError naming it; never KeyError, TypeError, IndexError or UnicodeDecodeError.
Needs no C++ tool."""

import os
import shutil
import tempfile
import unittest

from needs import NUMPY_MISSING, module_or_skip, optional_module

np = module_or_skip("numpy", NUMPY_MISSING)
module_or_skip("yaml", "PyYAML missing (Debian: python3-yaml)")
Image = optional_module("PIL.Image")
HAVE_PIL = Image is not None

import handscan
from handscan import clip as hc

needs_pil = unittest.skipUnless(HAVE_PIL, "Pillow missing (Debian: python3-pil)")


def cv_matrix(rows, cols, values, indent, dt="d"):
    """An !!opencv-matrix node the way cv::FileStorage writes one (YAML, doubles as %.16e)."""
    pad = " " * indent

    def num(v):
        if dt in "ucwsi":
            return "%d" % v
        return "0." if v == 0 else ("1." if v == 1 else "%.16e" % v)
    return ("!!opencv-matrix\n%srows: %d\n%scols: %d\n%sdt: %s\n%sdata: [ %s ]\n"
            % (pad, rows, pad, cols, pad, dt, pad, ", ".join(num(v) for v in values)))


def pinhole_yaml(indent, fx=400.0):
    pad = " " * indent
    return ("%swidth: 32\n%sheight: 24\n%sK: %s%sdist: %s%sR: %s%st: %s" % (
        pad, pad, pad, cv_matrix(3, 3, [fx, 0, 16, 0, fx, 12, 0, 0, 1], indent + 3),
        pad, cv_matrix(1, 5, [-0.1, 0.01, 0, 0, 0], indent + 3),
        pad, cv_matrix(3, 3, [1, 0, 0, 0, 1, 0, 0, 0, 1], indent + 3),
        pad, cv_matrix(3, 1, [10.5, -3, 400], indent + 3)))


def rig_yaml(cameras=("cam_00", "cam_01", "cam_02", "cam_03")):
    text = "%YAML:1.0\n---\ncameras:\n"
    for i, name in enumerate(cameras):
        text += "   -\n      name: %s\n      role: %s\n" % (name, "scanner" if i < 2 else "marker")
        text += pinhole_yaml(6, fx=400.0 + i)
    text += "projector:\n" + pinhole_yaml(3, fx=900.0)
    return text


def npy_with_header(header, body=b""):
    """A .npy file (format 1.0) with the header dict text as given."""
    h = header.encode("latin-1")
    h += b" " * (63 - (10 + len(h)) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(h).to_bytes(2, "little") + h + body


def write(path, data):
    """Writes data (bytes or text) to path, or makes path a folder for "DIR"; whatever was
    there before goes."""
    if os.path.isdir(path):
        shutil.rmtree(path)
    elif os.path.lexists(path):
        os.remove(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    if data == "DIR":
        os.makedirs(path)
        return
    with open(path, "wb" if isinstance(data, bytes) else "w") as f:
        f.write(data)


class ClipDir(unittest.TestCase):
    """A clip of 2 poses and 4 cameras: frames/pose_NNNN/cam_NN.png, truth/depth, rig.yaml."""

    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="handscan-clip-")
        self.rig_path = os.path.join(self.dir, "rig.yaml")
        write(self.rig_path, rig_yaml())
        rng = np.random.default_rng(5)
        self.frames = {}
        for pose in range(2):
            for c in range(4):
                name = "cam_%02d" % c
                path = os.path.join(self.dir, "frames", "pose_%04d" % pose, name + ".png")
                os.makedirs(os.path.dirname(path), exist_ok=True)
                img = rng.integers(0, 256, (24, 32), dtype=np.uint8)
                self.frames[pose, name] = img
                if HAVE_PIL:
                    Image.fromarray(img).save(path)
                else:
                    write(path, b"")
            depth = os.path.join(self.dir, "truth", "depth", "pose_%04d" % pose, "cam_00.npy")
            os.makedirs(os.path.dirname(depth), exist_ok=True)
            np.save(depth, np.full((24, 32), 400.0 + pose, np.float32))
        self.clip = handscan.open_clip(self.dir)

    def tearDown(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    def rig_with(self, text):
        """clip.rig, once rig.yaml holds `text`."""
        write(self.rig_path, text)
        return self.clip.rig

    def assert_rig_error(self, text, message):
        """rig() on `text` raises ValueError(rig.yaml path + ": " + message...)."""
        write(self.rig_path, text)
        with self.assertRaises(ValueError) as e:
            self.clip.rig()
        self.assertTrue(str(e.exception).startswith(self.rig_path + ": " + message),
                        "%r does not start with %r" % (str(e.exception), message))
        return str(e.exception)


class RigTest(ClipDir):
    def test_rig_reads_as_cv_writes_it(self):
        rig = self.clip.rig()
        self.assertEqual([c["name"] for c in rig["cameras"]], ["cam_00", "cam_01", "cam_02",
                                                             "cam_03"])
        cam = rig["cameras"][1]
        self.assertEqual((cam["role"], cam["width"], cam["height"]), ("scanner", 32, 24))
        np.testing.assert_array_equal(cam["K"], [[401, 0, 16], [0, 401, 12], [0, 0, 1]])
        self.assertEqual(cam["K"].dtype, np.float64)
        self.assertEqual(cam["dist"].shape, (1, 5))
        self.assertEqual(cam["t"].shape, (3, 1))
        self.assertEqual(rig["projector"]["K"][0, 0], 900.0)

    def test_matrix_without_data_names_file_camera_and_field(self):
        text = rig_yaml().replace("         data: [ 4.0300000000000000e+02, 0., "
                                  "1.6000000000000000e+01, 0., 4.0300000000000000e+02, "
                                  "1.2000000000000000e+01, 0., 0., 1. ]\n", "", 1)
        self.assertNotEqual(text, rig_yaml())
        self.assertEqual(self.assert_rig_error(text, "cam_03: K: no 'data'"),
                         "%s: cam_03: K: no 'data'" % self.rig_path)
        self.assert_rig_error(rig_yaml().replace("         rows: 3\n", "", 1),
                              "cam_00: K: no 'rows'")

    def test_bytes_that_are_not_utf8(self):
        raw = rig_yaml().encode()
        at = raw.index(b"cam_02")
        msg = self.assert_rig_error(raw[:at] + b"cam_\xff\xfe2" + raw[at + 6:], "line ")
        self.assertIn("expected UTF-8 text (got byte 0xff at offset %d)" % (at + 4), msg)

    def test_cut_empty_and_not_yaml(self):
        text = rig_yaml()
        for cut in (len(text) // 3, len(text) // 2, len(text) - 30, 12, 11):
            with self.subTest(cut=cut):
                write(self.rig_path, text[:cut])
                with self.assertRaises(ValueError) as e:
                    self.clip.rig()
                self.assertTrue(str(e.exception).startswith(self.rig_path + ": "),
                                str(e.exception))
        self.assert_rig_error("", "empty (expected a cv::FileStorage YAML mapping)")
        self.assert_rig_error("%YAML:1.0", "empty")
        self.assert_rig_error("%YAML:1.0\n---\n", "empty")
        self.assert_rig_error("cameras: [1, 2\n", "line 2: not YAML: while parsing a flow "
                              "sequence expected ',' or ']'")
        self.assert_rig_error("- 1\n- 2\n", "top level: expected a mapping (got '[1, 2]')")
        self.assert_rig_error("[" * 5000, "")
        self.assert_rig_error("a: !!int zz\n", "not YAML")
        self.assert_rig_error("a: !!binary '*'\n", "")

    def test_wrong_types_and_shapes(self):
        text = rig_yaml()
        k0 = cv_matrix(3, 3, [400, 0, 16, 0, 400, 12, 0, 0, 1], 9)
        cases = [
            (text.replace("data: [ -1.0000000000000001e-01", "data: [ abc", 1),
             "cam_00: dist: data[0]: expected a number (got 'abc')"),
            (text.replace(k0, k0.replace("data: [ 4.0000000000000000e+02, 0., 1.6",
                                         "data: [ 1.6", 1), 1),
             "cam_00: K: data: expected 9 numbers (rows 3 x cols 3) (got '7 numbers')"),
            (text.replace(k0, k0.replace("rows: 3", "rows: 99999999999999999999999", 1), 1),
             "cam_00: K: data: expected 299999999999999999999997 numbers"),
            (text.replace(k0, k0.replace("rows: 3", "rows: -3", 1), 1),
             "cam_00: K: rows: expected a count >= 0 (got '-3')"),
            (text.replace(k0, k0.replace("rows: 3", "rows: three", 1), 1),
             "cam_00: K: rows: expected a count >= 0 (got 'three')"),
            (text.replace(k0, k0.replace("dt: d", "dt: [d]", 1), 1),
             "cam_00: K: dt: expected one of u c w s i f d"),
            (text.replace(k0, k0.replace("dt: d", "dt: q", 1), 1),
             "cam_00: K: dt: expected one of u c w s i f d"),
            (text.replace(k0, k0.replace("dt: d", "dt: u", 1), 1),
             "cam_00: K: data[0]: expected an integer in 0..255 (dt u) (got '400.0')"),
            (text.replace(k0, k0.replace("data: [ 4.0000000000000000e+02, 0., 1.6",
                                         "data: [ [1], 0., 1.6", 1), 1),
             "cam_00: K: data[0]: expected a number (got '[1]')"),
            (text.replace(k0, k0.replace("data: [ 4.0000000000000000e+02, 0., 1.6",
                                         "data: [ " + "9" * 400 + ", 0., 1.6", 1), 1),
             "cam_00: K: data[0]: expected a number a double can hold"),
            (text.replace(k0, k0.replace("data: [ ", "data: \"", 1).replace(" ]", "\"", 1),
                          1), "cam_00: K: data: expected a list of numbers"),
            (text.replace("K: !!opencv-matrix\n         rows: 3\n", "K: !!opencv-matrix\n"
                          "         rows: 2\n", 1),
             "cam_00: K: data: expected 6 numbers"),
            (text.replace("K: !!opencv-matrix", "K: !!opencv-matrix [1, 2]\n         x:", 1),
             "line "),
            (text.replace("      width: 32\n", "      width: wide\n", 1),
             "cam_00: width: expected a positive integer (pixels) (got 'wide')"),
            (text.replace("      height: 24\n", "      height: -24\n", 1),
             "cam_00: height: expected a positive integer (pixels) (got '-24')"),
            (text.replace("      role: marker\n", "      role: [marker]\n", 1),
             "cam_02: role: expected scanner or marker (got '['marker']')"),
            (text.replace("      name: cam_01\n", "      name: cam_00\n", 1),
             "cameras[1]: name: expected a name no camera before has (got 'cam_00')"),
            (text.replace("      name: cam_01\n", "      name: \"\"\n", 1),
             "cameras[1]: name: expected a camera name (got '')"),
            (text.replace("cameras:\n", "cameras: 5\nother:\n", 1),
             "cameras: expected a non-empty list of cameras (got '5')"),
            (text.replace("cameras:\n", "nothing:\n", 1), "cameras: missing"),
            (text.replace("projector:\n", "p:\n", 1), "projector: missing"),
            (text.replace("projector:\n", "projector: 7\np:\n", 1),
             "projector: expected a mapping of width, height, K, dist, R, t (got '7')"),
        ]
        for bad, message in cases:
            with self.subTest(message[:40]):
                self.assert_rig_error(bad, message)

    def test_matrix_of_the_wrong_shape_or_not_a_matrix(self):
        text = rig_yaml()
        t0 = cv_matrix(3, 1, [10.5, -3, 400], 9)
        self.assert_rig_error(text.replace(t0, cv_matrix(2, 2, [1, 2, 3, 4], 9), 1),
                              "cam_00: t: expected a 3x1 matrix (got 'a 2x2 matrix')")
        self.assert_rig_error(text.replace(t0, "[ 10.5, -3, 400 ]\n", 1),
                              "cam_00: t: expected a 3x1 !!opencv-matrix (got '[10.5, -3, 400]')")
        self.assert_rig_error(text.replace(t0, cv_matrix(3, 1, [0, 0, 1], 9)
                                           .replace("[ 0.", "[ .nan", 1), 1),
                              "cam_00: t: expected finite numbers (got 'nan')")
        self.assert_rig_error(text.replace("      R: " + cv_matrix(3, 3, [1, 0, 0, 0, 1, 0, 0,
                                                                        0, 1], 9), "", 1),
                              "cam_00: R: missing")

    def test_long_and_odd_names_read(self):
        name = "x" * 100000
        rig = self.rig_with(rig_yaml().replace("name: cam_01\n", "name: %s\n" % name, 1))()
        self.assertEqual(rig["cameras"][1]["name"], name)
        self.assert_rig_error(rig_yaml().replace("name: cam_01\n", "name: %s\n" % name, 1)
                              .replace("dt: d", "dt: z"), "cam_00: K: dt")

    def test_missing_file_names_it(self):
        os.remove(self.rig_path)
        with self.assertRaises(FileNotFoundError) as e:
            self.clip.rig()
        self.assertEqual(e.exception.filename, self.rig_path)
        self.assertIn(self.rig_path, str(e.exception))
        write(self.rig_path, "DIR")
        with self.assertRaisesRegex(ValueError, "rig.yaml: cannot read \\(Is a directory\\)"):
            self.clip.rig()

    def test_generic_reader_keeps_channels_aliases_and_integers(self):
        path = os.path.join(self.dir, "other.yaml")
        write(path, "%YAML:1.0\n---\nimg: !!opencv-matrix\n   rows: 1\n   cols: 2\n   dt: 3u\n"
                    "   data: [ 1, 2, 3, 4, 5, 255 ]\nlabels: !!opencv-matrix\n   rows: 2\n"
                    "   cols: 1\n   dt: i\n   data: [ -7, 2147483647 ]\n"
                    "a: &x [1, 2]\nb: *x\nself: &s [*s]\n")
        j = hc.read_opencv_yaml(path)
        self.assertEqual(j["img"].shape, (1, 2, 3))
        self.assertEqual(j["img"].dtype, np.uint8)
        self.assertEqual(j["labels"].tolist(), [[-7], [2147483647]])
        self.assertIs(j["a"], j["b"])
        self.assertIs(j["self"][0], j["self"])
        write(path, "labels: !!opencv-matrix\n   rows: 1\n   cols: 1\n   dt: i\n"
                    "   data: [ 2147483648 ]\n")
        with self.assertRaisesRegex(ValueError, r"other\.yaml: labels: data\[0\]: expected an "
                                    r"integer in -2147483648\.\.2147483647 \(dt i\)"):
            hc.read_opencv_yaml(path)
        # Aliases are resolved once: a billion laughs stays small.
        lol = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
            "%s: &%s [%s]\n" % (chr(98 + i), chr(98 + i), ", ".join(["*" + chr(97 + i)] * 10))
            for i in range(8))
        write(path, lol)
        self.assertEqual(len(hc.read_opencv_yaml(path)["i"]), 10)


class FramesAndDepthTest(ClipDir):
    def assert_damage_names_the_file(self, path, what, content, message, damage, read):
        """The file at path emptied, then damage(content) written there: read() raises
        ValueError saying "path: message" first."""
        with self.subTest(what):
            write(path, b"")
            damage(content)
            with self.assertRaises(ValueError) as e:
                read()
            self.assertTrue(str(e.exception).startswith(path + ": " + message),
                            str(e.exception))

    @needs_pil
    def test_frames_and_depth_read_back(self):
        self.assertEqual(self.clip.poses, 2)
        self.assertEqual(self.clip.cameras, ["cam_00", "cam_01", "cam_02", "cam_03"])
        np.testing.assert_array_equal(self.clip.frame(1, "cam_02"), self.frames[1, "cam_02"])
        self.assertEqual(self.clip.depth(1, "cam_00")[3, 4], 401.0)

    @needs_pil
    def test_damaged_png_names_the_file(self):
        path = self.clip.frame_path(0, "cam_01")
        with open(path, "rb") as f:
            data = f.read()

        def damage(content):
            if content is None:
                Image.fromarray(np.zeros((4, 4), np.uint16)).save(path)
            else:
                write(path, content)
        for what, content, message in (
                ("cut", data[:len(data) // 2], "not a readable PNG"),
                ("header only", data[:40], "not a readable PNG"),
                ("empty", b"", "not a readable PNG"),
                ("garbage", b"\x89PNG\r\n\x1a\n" + b"\xff" * 100, "not a readable PNG"),
                ("a folder", "DIR", "not a readable PNG"),
                ("16-bit", None, "mode: expected an 8-bit grey or RGB PNG (got 'I")):
            self.assert_damage_names_the_file(path, what, content, message, damage,
                                              lambda: self.clip.frame(0, "cam_01"))
        with self.assertRaises(FileNotFoundError):
            self.clip.frame(0, "cam_09")

    def test_damaged_depth_names_the_file(self):
        path = os.path.join(self.dir, "truth", "depth", "pose_0000", "cam_00.npy")
        with open(path, "rb") as f:
            data = f.read()

        def damage(content):
            if content is None:
                np.save(path, np.array([{"a": 1}], dtype=object), allow_pickle=True)
            elif isinstance(content, np.ndarray):
                np.save(path, content)
            else:
                write(path, content)
        for what, content, message in (
                ("cut", data[:len(data) // 2], "not a .npy array"),
                ("cut in the header", data[:40], "not a .npy array"),
                ("empty", b"", "magic: expected a .npy file"),
                ("pickle", None, "not a .npy array"),
                ("huge shape", npy_with_header("{'descr': '<f4', 'fortran_order': False, "
                                               "'shape': (10000000000000000000000, 2), }"),
                 "not a .npy array"),
                ("shape 10^6 x 10^6", npy_with_header("{'descr': '<f4', 'fortran_order': "
                                                      "False, 'shape': (1000000, 1000000), }"),
                 "not a .npy array"),
                ("negative shape", npy_with_header("{'descr': '<f4', 'fortran_order': False, "
                                                   "'shape': (-1, 2), }"), "not a .npy array"),
                ("cut header text", npy_with_header("{'descr': '<f4', 'fortran_"),
                 "not a .npy array"),
                ("a folder", "DIR", "cannot read (Is a directory)"),
                ("3-D", np.zeros((2, 2, 2), np.float32), "array: expected float H x W"),
                ("ints", np.zeros((2, 2), np.int32), "array: expected float H x W")):
            self.assert_damage_names_the_file(path, what, content, message, damage,
                                              lambda: self.clip.depth(0, "cam_00"))
        with self.assertRaises(FileNotFoundError):
            self.clip.depth(0, "cam_05")

    def test_a_pose_that_is_a_file_is_not_a_clip(self):
        shutil.rmtree(os.path.join(self.dir, "frames"))
        write(os.path.join(self.dir, "frames", "pose_0000"), b"")
        with self.assertRaisesRegex(ValueError, r"pose_0000: expected a folder of PNG frames"):
            handscan.open_clip(self.dir)


if __name__ == "__main__":
    unittest.main()
