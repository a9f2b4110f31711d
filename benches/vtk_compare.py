#!/usr/bin/env python3
"""Peer comparison: VTK's GPU ray caster against dvr on the same scene.

    python3 benches/vtk_compare.py SCENE.toml [--dvr PATH] [--rounds 5] [--frames 5]
        [--warmup 2] [--width W --height H] [--method raycast] [--step S] [--out DIR] [--json]

Renders the scene with VTK's ``vtkGPUVolumeRayCastMapper`` in an offscreen window (on a machine
without a GPU that is Mesa's llvmpipe, as dvr runs on lavapipe; ``LP_NUM_THREADS`` sets the
threads of both) and with ``dvr``, and reports

- per-frame times, interleaved round by round: each round times one VTK block (``--warmup``
  frames, then ``--frames`` frames each timed around ``renWin.Render()`` plus
  ``renWin.WaitForCompletion()``, i.e. glFinish; the block's median), then one
  ``dvr bench SCENE --json`` block (its ``gpu_ms_median``, the GPU timestamps' per-frame time;
  ``--dvr-time wall`` uses ``wall_ms_median``, submission to fence, instead). Per renderer: the
  median of the round medians and their min..max over the rounds; the ratio VTK ms / dvr ms per
  round (> 1: dvr is faster) and its median;
- both images' errors against dvr's exact CPU reference (``dvr render --method reference``,
  rendered once per scene, size and step and cached in ``--out``), measured by ``dvr compare``
  on the RGB channels: VTK's float readback is written as a PFM, dvr's EXR is converted to a PFM
  too (so neither error includes alpha; if the conversion fails, dvr's EXR is compared as it is,
  alpha included, and the report says so).

Images (``vtk.png``, ``vtk.pfm``, ``dvr.png``, ``dvr.exr``, ``reference_SCENE_WxH.exr`` and the
``*.rgb.pfm`` conversions) stay in ``--out`` (default: a new temporary directory, printed). Standard library only, besides ``vtk``.

Exit status: 0 when done, and also when the comparison cannot run here (VTK not installed,
``DVR_VTK_DISABLE=1``, no offscreen OpenGL, or a scene VTK cannot draw: a synthetic volume,
shadows, opaque geometry, MIP/MinIP/X-ray, pre-classification or pre-integration, a threshold
window); 2 on bad input (a missing or malformed scene, a missing dvr binary, dvr failing), after
one line ``vtk_compare: ...`` on stderr.

How the VTK scene is made to match ours (docs/MODEL.md §1-§5, docs/MODEL.md):

- World = box space. The volume is a vtkImageData of *cell* scalars, dims + 1 points, spacing
  ``2h/n`` and origin ``-h`` per axis (``h = E / (2 max E)``, ``E = dims * spacing``), so its
  bounds are exactly our box [-h, h], cell (i, j, k) is voxel (i, j, k) with its centre where ours
  is, and VTK's 3D texture (linear, clamp-to-edge) reconstructs as ours does. No orientation
  from the file is applied (dvr applies none either).
- Camera: eye -> SetPosition, target -> SetFocalPoint, up -> SetViewUp, fov_y -> SetViewAngle
  (vertical); orthographic -> ParallelProjectionOn + SetParallelScale(ortho_height / 2). The
  clipping range is set from the box's corners, wide enough not to clip. Image W x H, no
  multisampling, the scene's background.
- Transfer function: our ``x`` in [0, 1] is relative to the window [lo, hi] (``volume.window``,
  else the data's finite min..max, after NIfTI's scl_slope/scl_inter): VTK's points sit at the
  raw value ``lo + x (hi - lo)`` (mapped back through slope/inter, since VTK sees the stored
  values), colour in a vtkColorTransferFunction (RGB space, linear), opacity in a
  vtkPiecewiseFunction, both clamping outside their points as ours does, duplicate x allowed (a
  jump). ``SetScalarOpacityUnitDistance(opacity_unit)``: our ``a`` is the opacity of a slab
  ``opacity_unit`` box units thick, and VTK corrects its table by ``d / unit`` the same way.
- Sampling: ``AutoAdjustSampleDistancesOff``, ``LockSampleDistanceToInputSpacingOff``,
  ``SetSampleDistance(step)`` in world (= box) units, ``SetUseJittering(0)``, image sample
  distance 1, linear interpolation.
- Shading only with [shading]: ambient/diffuse/specular, a headlight (VTK's default light) or,
  with ``shading.light_dir``, one directional scene light; two-sided lighting.
"""

# What VTK cannot match exactly (printed with every report: see VTK_LIMITS).
VTK_LIMITS = [
    "sample placement: VTK samples at entry + k*step (k >= 1; without jitter it offsets the ray "
    "by one full step) and gives every sample a full step's opacity up to the exit; dvr and the "
    "reference sample segment midpoints, entry + (k + 1/2)*step, the last segment clipped to the "
    "exit. At equal step VTK's samples lie half a step further along each ray than ours.",
    "early termination: VTK stops a ray at opacity > 1 - 1/255 (fixed in its shader); dvr's "
    "raycast stops at 1 - 1/(510 M) by default (or render.early_termination); the reference never "
    "stops.",
    "opacity correction: VTK corrects a 1D table (about 1024+ entries over the data range) by "
    "1 - (1 - a)^(step / unit) and leaves entries with a <= 1e-4 uncorrected; dvr interpolates "
    "optical depth in a 16384-entry table; the reference evaluates the transfer function exactly.",
    "framebuffer: VTK composites into and reads back an 8-bit RGBA framebuffer (error up to "
    "1/510 per channel, colours clamped to [0, 1]); dvr's EXR is float.",
    "the error is measured on RGB only (VTK's readback has no meaningful alpha); dvr's too.",
    "shading (only with [shading]): VTK lights with Phong (reflection vector, |r.v|^p, the "
    "specular only where n.l > 0) where docs/MODEL.md §5 has Blinn-Phong |n.h|^p; the script gives VTK "
    "p/4, whose lobe matches Blinn-Phong's near its peak. VTK's gradient is of the raw scalar, "
    "ours of the windowed one (they differ where the window clamps), and VTK leaves a sample "
    "with zero gradient ambient-only where ours stays unshaded (c' = c). With shading.light_dir "
    "VTK needs a scene light, and on that path its ambient term is ambient * the light's ambient "
    "colour (white here), not ambient * the sample colour as in docs/MODEL.md §5 and in VTK's headlight "
    "path: such images come out greyer.",
    "timing: VTK's Render() is its whole frame (clear, depth copy, proxy geometry, ray casting, "
    "the blit of its offscreen framebuffer) measured on the host clock to glFinish; dvr bench's "
    "gpu_ms is GPU timestamps around the frame's passes (--dvr-time wall: submission to fence).",
]

import argparse
import gzip
import itertools
import json
import math
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import time
import zlib

try:
    import tomllib
except ImportError:  # Python < 3.11
    tomllib = None

PROG = "vtk_compare"
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_DVR = os.path.join(REPO, "target", "release", "dvr")

DEFAULT_STEP = 1.0 / 256.0
DEFAULT_OPACITY_UNIT = 1.0 / 256.0


class Fail(Exception):
    """A one-line error: exit 2."""


class Skip(Exception):
    """The comparison cannot run here: a one-line message, exit 0."""


def note(message):
    print(f"{PROG}: {message}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# The scene (the keys the comparison needs, with dvr's defaults: src/scene/validate.rs)
# --------------------------------------------------------------------------------------------


def _number(value, key, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise Fail(f"{key} must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise Fail(f"{key} must be positive, got {value!r}")
    return float(value)


def _vec(value, key, n=3):
    if not isinstance(value, list) or len(value) != n:
        raise Fail(f"{key} must be a list of {n} numbers, got {value!r}")
    return [_number(v, f"{key}[{i}]") for i, v in enumerate(value)]


def _table(doc, name, path):
    value = doc.get(name, {})
    if not isinstance(value, dict):
        raise Fail(f"{path}: [{name}] must be a table")
    return value


def load_scene(path, args):
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as e:
        raise Fail(f"{path}: cannot read the scene: {e.strerror or e}")
    except tomllib.TOMLDecodeError as e:
        raise Fail(f"{path}: not valid TOML: {e}")
    scene_dir = os.path.dirname(os.path.abspath(path))
    try:
        volume = _table(doc, "volume", path)
        transfer = _table(doc, "transfer", path)
        camera = _table(doc, "camera", path)
        render = _table(doc, "render", path)
        s = {"path": os.path.abspath(path), "stem": os.path.splitext(os.path.basename(path))[0]}
        # What VTK cannot draw at all: say so and stop (exit 0).
        if "synthetic" in volume:
            raise Skip(
                f"{path}: volume.synthetic = {volume['synthetic']!r} is generated inside dvr; VTK "
                "cannot read it, so there is nothing to compare (use a scene with volume.path)"
            )
        if "path" not in volume or not isinstance(volume["path"], str):
            raise Fail(f"{path}: volume.path is missing (or not a string)")
        s["volume"] = os.path.normpath(os.path.join(scene_dir, volume["path"]))
        s["window"] = None
        if "window" in volume:
            s["window"] = _vec(volume["window"], "volume.window", 2)
            if s["window"][0] == s["window"][1]:
                raise Skip(
                    f"{path}: volume.window [{s['window'][0]}, {s['window'][1]}] is a threshold "
                    "(lo = hi), which VTK's piecewise transfer functions cannot express"
                )
        points = transfer.get("points")
        if not isinstance(points, list) or not points:
            raise Fail(f"{path}: transfer.points must be a non-empty list of [x, r, g, b, a]")
        s["points"] = [_vec(p, f"transfer.points[{i}]", 5) for i, p in enumerate(points)]
        s["opacity_unit"] = _number(
            transfer.get("opacity_unit", DEFAULT_OPACITY_UNIT), "transfer.opacity_unit", True
        )
        classification = transfer.get("classification", "post")
        if classification != "post":
            raise Skip(
                f"{path}: transfer.classification = {classification!r}: VTK's ray caster "
                "classifies after interpolation only (post); compare a post scene"
            )
        s["eye"] = _vec(camera.get("eye", [0.0, 0.0, 2.5]), "camera.eye")
        s["target"] = _vec(camera.get("target", [0.0, 0.0, 0.0]), "camera.target")
        s["up"] = _vec(camera.get("up", [0.0, 1.0, 0.0]), "camera.up")
        projection = camera.get("projection", "perspective")
        if projection not in ("perspective", "orthographic"):
            raise Fail(f"{path}: camera.projection must be perspective or orthographic")
        s["orthographic"] = projection == "orthographic"
        s["fov_y"] = _number(camera.get("fov_y", 30.0), "camera.fov_y", True)
        s["ortho_height"] = _number(camera.get("ortho_height", 1.2), "camera.ortho_height", True)
        for side in ("width", "height"):
            value = getattr(args, side) or camera.get(side, 256)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 16384:
                raise Fail(f"camera.{side} must be a whole number in [1, 16384], got {value!r}")
            s[side] = value
        compositing = render.get("compositing", "under")
        if compositing not in ("under", "over"):
            raise Skip(
                f"{path}: render.compositing = {compositing!r}: this comparison covers the "
                "emission-absorption integral (under/over) only"
            )
        s["compositing"] = compositing
        s["background"] = _vec(render.get("background", [0.0, 0.0, 0.0]), "render.background")
        s["step"] = None
        s["slices"] = None
        if args.step is not None:
            s["step"] = _number(args.step, "--step", True)
        elif "step" in render:
            s["step"] = _number(render["step"], "render.step", True)
        elif "slices" in render:
            s["slices"] = int(_number(render["slices"], "render.slices", True))
        else:
            s["step"] = DEFAULT_STEP
        s["method"] = args.method or render.get("method", "slice3d")
        if "shadow" in doc:
            raise Skip(
                f"{path}: the scene casts shadows ([shadow]); VTK's ray caster has no matching "
                "light model (its volumetric scattering is another one)"
            )
        if doc.get("opaque"):
            raise Skip(f"{path}: the scene has [[opaque]] geometry, which this comparison does not build in VTK")
        s["shading"] = None
        if "shading" in doc:
            sh = _table(doc, "shading", path)
            s["shading"] = {
                "ambient": _number(sh.get("ambient", 0.3), "shading.ambient"),
                "diffuse": _number(sh.get("diffuse", 0.7), "shading.diffuse"),
                "specular": _number(sh.get("specular", 0.2), "shading.specular"),
                "shininess": _number(sh.get("shininess", 32.0), "shading.shininess"),
                "light_dir": _vec(sh["light_dir"], "shading.light_dir") if "light_dir" in sh else None,
            }
    except Fail as e:
        msg = str(e)
        raise Fail(msg if msg.startswith(path) else f"{path}: {msg}")
    return s


# --------------------------------------------------------------------------------------------
# Volume files (docs/FORMATS.md): NIfTI-1, NRRD (raw/gzip), .raw + .json
# --------------------------------------------------------------------------------------------

# name: (struct code, bytes, VTK scalar type name)
DTYPES = {
    "u8": ("B", 1, "VTK_UNSIGNED_CHAR"),
    "i8": ("b", 1, "VTK_SIGNED_CHAR"),
    "u16": ("H", 2, "VTK_UNSIGNED_SHORT"),
    "i16": ("h", 2, "VTK_SHORT"),
    "u32": ("I", 4, "VTK_UNSIGNED_INT"),
    "i32": ("i", 4, "VTK_INT"),
    "f32": ("f", 4, "VTK_FLOAT"),
    "f64": ("d", 8, "VTK_DOUBLE"),
}
NIFTI_TYPES = {2: "u8", 256: "i8", 4: "i16", 512: "u16", 8: "i32", 768: "u32", 16: "f32", 64: "f64"}
NRRD_TYPES = {
    "u8": ("uchar", "unsigned char", "uint8", "uint8_t"),
    "i8": ("signed char", "int8", "int8_t", "char"),
    "u16": ("ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"),
    "i16": ("short", "short int", "signed short", "signed short int", "int16", "int16_t"),
    "u32": ("uint", "unsigned int", "uint32", "uint32_t"),
    "i32": ("int", "signed int", "int32", "int32_t"),
    "f32": ("float",),
    "f64": ("double",),
}


def _read_maybe_gzip(path):
    with open(path, "rb") as f:
        data = f.read()
    if data[:2] == b"\x1f\x8b":
        data = gzip.decompress(data)
    return data


def _to_little(data, dtype, big):
    """The voxels as little-endian bytes (VTK's import is native order; x86 and ARM are little)."""
    size = DTYPES[dtype][1]
    if size == 1 or big == (sys.byteorder == "big"):
        return data
    import array

    a = array.array(DTYPES[dtype][0])
    a.frombytes(data)
    a.byteswap()
    return a.tobytes()


def _spacing(values):
    return [abs(v) if math.isfinite(v) and v != 0 else 1.0 for v in values]


def read_nifti(path):
    data = _read_maybe_gzip(path)
    if len(data) < 348:
        raise Fail(f"{path}: not a NIfTI-1 file (shorter than its 348-byte header)")
    for e in "<>":
        size = struct.unpack(e + "i", data[:4])[0]
        if size in (348, 540):
            break
    else:
        raise Fail(f"{path}: not a NIfTI-1 file (sizeof_hdr is not 348)")
    if size == 540:
        raise Fail(f"{path}: NIfTI-2 is not supported (neither by dvr)")
    if data[344:347] != b"n+1":
        raise Fail(f"{path}: not a single-file NIfTI-1 (magic is not n+1)")
    dim = struct.unpack(e + "8h", data[40:56])
    code = struct.unpack(e + "h", data[70:72])[0]
    pixdim = struct.unpack(e + "8f", data[76:108])
    vox_offset, slope, inter = struct.unpack(e + "3f", data[108:120])
    if code not in NIFTI_TYPES:
        raise Fail(f"{path}: NIfTI datatype {code} is not supported")
    dtype = NIFTI_TYPES[code]
    ndim = dim[0]
    if not 1 <= ndim <= 7:
        raise Fail(f"{path}: NIfTI dim[0] = {ndim} is not 1 to 7")
    dims = [dim[i] if i <= ndim else 1 for i in (1, 2, 3)]
    if min(dims) < 1:
        raise Fail(f"{path}: NIfTI dims {dims} are not positive")
    offset = int(vox_offset) if vox_offset >= 348 else 352
    count = dims[0] * dims[1] * dims[2] * DTYPES[dtype][1]
    voxels = data[offset : offset + count]
    if len(voxels) != count:
        raise Fail(f"{path}: data is shorter than the header says")
    if not (math.isfinite(slope) and slope != 0):
        slope, inter = 1.0, 0.0
    elif not math.isfinite(inter):
        inter = 0.0
    return {
        "dims": dims,
        "spacing": _spacing([pixdim[1], pixdim[2], pixdim[3]]),
        "dtype": dtype,
        "data": _to_little(voxels, dtype, e == ">"),
        "slope": float(slope),
        "inter": float(inter),
    }


def read_raw(path):
    sidecar = os.path.splitext(path)[0] + ".json"
    try:
        with open(sidecar, encoding="utf-8") as f:
            meta = json.load(f)
    except OSError as e:
        raise Fail(f"{sidecar}: cannot read the raw volume's sidecar: {e.strerror or e}")
    except ValueError as e:
        raise Fail(f"{sidecar}: not valid JSON: {e}")
    try:
        dims = [int(v) for v in meta["dims"]]
        dtype = meta["dtype"]
        spacing = [float(v) for v in meta.get("spacing", [1, 1, 1])]
        big = meta.get("endian", "little") == "big"
        assert len(dims) == 3 and len(spacing) == 3 and dtype in DTYPES
    except (KeyError, TypeError, ValueError, AssertionError):
        raise Fail(f"{sidecar}: needs dims [nx, ny, nz] and dtype (u8, i8, u16, i16, u32, i32, f32, f64)")
    with open(path, "rb") as f:
        data = f.read()
    if len(data) != dims[0] * dims[1] * dims[2] * DTYPES[dtype][1]:
        raise Fail(f"{path}: size does not match {dims} x {dtype} from {sidecar}")
    return {"dims": dims, "spacing": _spacing(spacing), "dtype": dtype,
            "data": _to_little(data, dtype, big), "slope": 1.0, "inter": 0.0}


def read_nrrd(path):
    with open(path, "rb") as f:
        blob = f.read()
    if not blob.startswith(b"NRRD000"):
        raise Fail(f"{path}: not a NRRD file")
    end = blob.find(b"\n\n")
    header = blob[: end if end >= 0 else len(blob)].decode("latin-1").splitlines()
    fields = {}
    for line in header[1:]:
        if line.startswith("#") or ":" not in line:
            continue
        key, _, value = line.partition(":")
        fields[key.strip().lower()] = value.lstrip("=").strip()
    try:
        kind = fields["type"].lower()
        dtype = next(k for k, names in NRRD_TYPES.items() if kind in names)
        sizes = [int(v) for v in fields["sizes"].split()]
    except (KeyError, StopIteration, ValueError):
        raise Fail(f"{path}: NRRD needs a supported type and sizes")
    if len(sizes) > 3 or len(sizes) < 1:
        raise Fail(f"{path}: NRRD with {len(sizes)} dimensions is not supported here (1 to 3)")
    dims = sizes + [1] * (3 - len(sizes))
    spacing = [1.0, 1.0, 1.0]
    if "spacings" in fields:
        vals = [float(v) if v.lower() != "nan" else 1.0 for v in fields["spacings"].split()]
        spacing[: len(vals)] = vals[:3]
    elif "space directions" in fields:
        vecs = [v for v in fields["space directions"].replace(")", ") ").split() if v != "none"]
        norms = []
        for v in vecs:
            comps = [float(c) for c in v.strip("()").split(",") if c.strip()]
            norms.append(math.sqrt(sum(c * c for c in comps)))
        spacing[: len(norms)] = norms[:3]
    encoding = fields.get("encoding", "raw").lower()
    if encoding not in ("raw", "gzip", "gz"):
        raise Fail(f"{path}: NRRD encoding {encoding!r} is not supported here (raw, gzip)")
    if "data file" in fields or "datafile" in fields:
        name = fields.get("data file") or fields.get("datafile")
        with open(os.path.join(os.path.dirname(path), name), "rb") as f:
            payload = f.read()
    else:
        if end < 0:
            raise Fail(f"{path}: NRRD header has no end (blank line)")
        payload = blob[end + 2 :]
    if encoding != "raw":
        payload = gzip.decompress(payload)
    count = dims[0] * dims[1] * dims[2] * DTYPES[dtype][1]
    skip = int(fields.get("byte skip", "0"))
    payload = payload[len(payload) - count :] if skip == -1 else payload[skip : skip + count]
    if len(payload) != count:
        raise Fail(f"{path}: NRRD data is shorter than its sizes say")
    big = fields.get("endian", "little").lower() == "big"
    return {"dims": dims, "spacing": _spacing(spacing), "dtype": dtype,
            "data": _to_little(payload, dtype, big), "slope": 1.0, "inter": 0.0}


def read_volume(path):
    if not os.path.isfile(path):
        raise Fail(f"{path}: no such volume file")
    lower = path.lower()
    try:
        if lower.endswith((".nii", ".nii.gz")):
            return read_nifti(path)
        if lower.endswith((".nrrd", ".nhdr")):
            return read_nrrd(path)
        if lower.endswith(".raw"):
            return read_raw(path)
    except (OSError, EOFError, zlib.error) as e:
        raise Fail(f"{path}: cannot read the volume: {e}")
    raise Fail(f"{path}: unknown volume format (expected .nii, .nii.gz, .nrrd, .nhdr or .raw)")


def half_extent(vol):
    extent = [n * s for n, s in zip(vol["dims"], vol["spacing"])]
    longest = max(extent)
    return [e / (2.0 * longest) for e in extent]


# --------------------------------------------------------------------------------------------
# Images: PFM writing, EXR (dvr's: tiled, RLE or none) to PFM
# --------------------------------------------------------------------------------------------


def write_pfm(path, width, height, rgb_bottom_up):
    """PF, little-endian (negative scale), rows bottom to top: ``rgb_bottom_up`` as laid out."""
    with open(path, "wb") as f:
        f.write(b"PF\n%d %d\n-1.0\n" % (width, height))
        f.write(struct.pack("<%df" % (3 * width * height), *rgb_bottom_up))


def _rle_decode(data):
    out = bytearray()
    i = 0
    while i < len(data):
        count = data[i] - 256 if data[i] > 127 else data[i]
        i += 1
        if count < 0:
            out += data[i : i - count]
            i -= count
        else:
            out += bytes([data[i]]) * (count + 1)
            i += 1
    return bytes(out)


def _unpredict(data):
    t = bytes(itertools.accumulate(data, lambda a, b: (a + b - 128) & 0xFF))
    half = (len(t) + 1) // 2
    out = bytearray(len(t))
    out[0::2] = t[:half]
    out[1::2] = t[half:]
    return bytes(out)


def exr_to_rgb(path):
    """(width, height, floats RGB bottom-up) of a float EXR, scanline or tiled (one level),
    compression none, RLE or ZIP(S); raises ValueError for anything else."""
    b = open(path, "rb").read()
    if b[:4] != b"\x76\x2f\x31\x01":
        raise ValueError("not an EXR")
    flags = struct.unpack("<I", b[4:8])[0]
    tiled = bool(flags & 0x200)
    if flags & 0x1800:
        raise ValueError("deep or multi-part EXR")
    i, attrs = 8, {}
    while True:
        j = b.index(b"\0", i)
        name = b[i:j].decode()
        i = j + 1
        if not name:
            break
        j = b.index(b"\0", i)
        i = j + 1
        n = struct.unpack("<i", b[i : i + 4])[0]
        attrs[name] = b[i + 4 : i + 4 + n]
        i += 4 + n
    channels, k, cl = [], 0, attrs["channels"]
    while cl[k] != 0:
        j = cl.index(b"\0", k)
        name = cl[k:j].decode()
        ptype = struct.unpack("<i", cl[j + 1 : j + 5])[0]
        channels.append((name, ptype))
        k = j + 17
    if any(p != 2 for _, p in channels):
        raise ValueError("not all channels are 32-bit float")
    names = [c for c, _ in channels]
    x0, y0, x1, y1 = struct.unpack("<4i", attrs["dataWindow"])
    w, h = x1 - x0 + 1, y1 - y0 + 1
    comp = attrs["compression"][0]
    if comp not in (0, 1, 2, 3):
        raise ValueError(f"EXR compression {comp} is not supported here")
    nc = len(names)
    planes = {c: [0.0] * (w * h) for c in names}

    def decode(raw, size):
        if len(raw) == size or comp == 0:
            return raw
        return _unpredict(_rle_decode(raw) if comp == 1 else zlib.decompress(raw))

    def put(block, bx, by, bw, bh):
        vals = struct.unpack("<%df" % (len(block) // 4), block)
        at = 0
        for row in range(bh):
            for c in names:
                base = (by + row) * w + bx
                planes[c][base : base + bw] = vals[at : at + bw]
                at += bw

    if tiled:
        tw, th, mode = struct.unpack("<iiB", attrs["tiles"])
        if mode & 0xF:
            raise ValueError("mipmapped EXR")
        count = ((w + tw - 1) // tw) * ((h + th - 1) // th)
        offsets = struct.unpack("<%dQ" % count, b[i : i + 8 * count])
        for off in offsets:
            tx, ty, lx, ly, size = struct.unpack("<5i", b[off : off + 20])
            bx, by = tx * tw, ty * th
            bw, bh = min(tw, w - bx), min(th, h - by)
            put(decode(b[off + 20 : off + 20 + size], bw * bh * nc * 4), bx, by, bw, bh)
    else:
        lines = {0: 1, 1: 1, 2: 1, 3: 16}[comp]
        count = (h + lines - 1) // lines
        offsets = struct.unpack("<%dQ" % count, b[i : i + 8 * count])
        for off in offsets:
            y, size = struct.unpack("<ii", b[off : off + 8])
            by = y - y0
            bh = min(lines, h - by)
            put(decode(b[off + 8 : off + 8 + size], w * bh * nc * 4), 0, by, w, bh)
    for c in "RGB":
        if c not in planes:
            raise ValueError(f"no {c} channel")
    rgb = []
    for row in range(h - 1, -1, -1):  # EXR rows go top-down, PFM's bottom-up
        for col in range(w):
            p = row * w + col
            rgb += (planes["R"][p], planes["G"][p], planes["B"][p])
    return w, h, rgb


# --------------------------------------------------------------------------------------------
# dvr
# --------------------------------------------------------------------------------------------


def dvr_env():
    env = dict(os.environ)
    env.setdefault("DVR_VALIDATION", "0")  # validation layers would distort the timings
    env.setdefault("VK_LOADER_DEBUG", "error")
    return env


def run_dvr(dvr, argv, what):
    try:
        p = subprocess.run([dvr] + argv, capture_output=True, text=True, env=dvr_env())
    except OSError as e:
        raise Fail(f"{dvr}: cannot run dvr: {e.strerror or e}")
    if p.returncode not in (0,):
        lines = [l for l in p.stderr.splitlines() if l.strip() and "warning" not in l]
        why = lines[-1] if lines else f"exit status {p.returncode}"
        raise Fail(f"{what} failed: {why}")
    return p.stdout


def size_args(s):
    return ["--width", str(s["width"]), "--height", str(s["height"])]


def step_args(s, args):
    return ["--step", repr(s["step"])] if args.step is not None else []


def method_args(args):
    return ["--method", args.method] if args.method else []


def compare(dvr, actual, expected):
    out = run_dvr(dvr, ["compare", actual, expected], f"dvr compare {actual}")
    fields = dict(kv.split("=", 1) for kv in out.split() if "=" in kv)
    try:
        return float(fields["rmse"]), float(fields["max_abs"])
    except (KeyError, ValueError):
        raise Fail(f"dvr compare printed no rmse/max_abs: {out.strip()!r}")


def reference(dvr, s, args, out):
    """The CPU reference EXR for this scene, size and step, cached in ``out``."""
    tag = f"{s['width']}x{s['height']}" + (f"_step{args.step:g}" if args.step is not None else "")
    exr = os.path.join(out, f"reference_{s['stem']}_{tag}.exr")
    stamp = exr + ".key"
    key = json.dumps({
        "scene": s["path"], "scene_mtime": os.path.getmtime(s["path"]),
        "volume": s["volume"], "volume_mtime": os.path.getmtime(s["volume"]),
        "dvr_mtime": os.path.getmtime(dvr), "tag": tag,
    }, sort_keys=True)
    try:
        if os.path.isfile(exr) and open(stamp).read() == key:
            note(f"reference: cached {exr}")
            return exr
    except OSError:
        pass
    note(f"reference: dvr render --method reference {tag} (CPU, once per scene and size) ...")
    t0 = time.perf_counter()
    run_dvr(dvr, ["render", s["path"], "-o", exr[:-4] + ".png", "--exr", exr, "--method", "reference"]
            + size_args(s) + step_args(s, args), "dvr render --method reference")
    note(f"reference: {time.perf_counter() - t0:.1f} s -> {exr}")
    with open(stamp, "w") as f:
        f.write(key)
    return exr


def dvr_bench(dvr, s, args):
    argv = ["bench", s["path"], "--frames", str(args.frames), "--warmup", str(args.warmup), "--json"]
    out = run_dvr(dvr, argv + method_args(args) + size_args(s) + step_args(s, args), "dvr bench")
    for line in reversed(out.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except ValueError:
                break
    raise Fail("dvr bench --json printed no JSON line")


# --------------------------------------------------------------------------------------------
# VTK
# --------------------------------------------------------------------------------------------

PROBE = (
    "import vtk\n"
    "vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_ERROR)\n"
    "w = vtk.vtkRenderWindow(); w.SetOffScreenRendering(1); w.SetSize(8, 8)\n"
    "w.AddRenderer(vtk.vtkRenderer()); w.Render()\n"
    "print('ok' if w.SupportsOpenGL() else 'no-opengl')\n"
)


def import_vtk():
    if os.environ.get("DVR_VTK_DISABLE", "") not in ("", "0"):
        raise Skip("VTK is not installed (simulated by DVR_VTK_DISABLE); `python3 -m pip install vtk` to compare with VTK")
    try:
        import vtk  # noqa: F401
    except Exception:  # ImportError, or a broken install's OSError
        raise Skip("VTK is not installed; `python3 -m pip install vtk` to compare with VTK")
    # An offscreen window that cannot be made can abort the process: probe in a child first.
    try:
        p = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120)
        ok = p.returncode == 0 and p.stdout.strip().endswith("ok")
    except (OSError, subprocess.TimeoutExpired):
        ok = False
    if not ok:
        raise Skip("VTK cannot make an offscreen OpenGL render window here (no EGL/OSMesa/X); nothing compared")
    vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_ERROR)
    return vtk


class VtkScene:
    def __init__(self, vtk, s, vol):
        self.vtk = vtk
        self.w, self.h = s["width"], s["height"]
        nx, ny, nz = vol["dims"]
        h = half_extent(vol)
        self.half = h

        importer = vtk.vtkImageImport()
        importer.CopyImportVoidPointer(vol["data"], len(vol["data"]))
        importer.SetDataScalarType(getattr(vtk, DTYPES[vol["dtype"]][2]))
        importer.SetNumberOfScalarComponents(1)
        importer.SetWholeExtent(0, nx - 1, 0, ny - 1, 0, nz - 1)
        importer.SetDataExtentToWholeExtent()
        importer.Update()
        voxels = importer.GetOutput().GetPointData().GetScalars()
        scalars = voxels.NewInstance()
        scalars.DeepCopy(voxels)
        scalars.SetName("voxels")
        # Cell data: the image's cells are our voxels, its bounds our box [-h, h].
        image = vtk.vtkImageData()
        image.SetDimensions(nx + 1, ny + 1, nz + 1)
        image.SetSpacing(2 * h[0] / nx, 2 * h[1] / ny, 2 * h[2] / nz)
        image.SetOrigin(-h[0], -h[1], -h[2])
        image.GetCellData().SetScalars(scalars)
        self.image = image

        get_range = getattr(scalars, "GetFiniteRange", scalars.GetRange)
        raw_min, raw_max = get_range()
        slope, inter = vol["slope"], vol["inter"]
        lo, hi = s["window"] or sorted([slope * raw_min + inter, slope * raw_max + inter])
        if lo == hi:
            raise Skip(f"{s['volume']}: the volume is constant ({lo}); its default window is a threshold VTK cannot express")
        self.window = (lo, hi)

        color = vtk.vtkColorTransferFunction()
        color.SetColorSpaceToRGB()
        color.HSVWrapOff()
        color.SetClamping(1)
        color.AllowDuplicateScalarsOn()
        opacity = vtk.vtkPiecewiseFunction()
        opacity.SetClamping(1)
        opacity.AllowDuplicateScalarsOn()
        for x, r, g, b, a in s["points"]:
            raw = (lo + x * (hi - lo) - inter) / slope
            color.AddRGBPoint(raw, r, g, b)
            opacity.AddPoint(raw, a)

        prop = vtk.vtkVolumeProperty()
        prop.SetColor(color)
        prop.SetScalarOpacity(opacity)
        prop.SetScalarOpacityUnitDistance(s["opacity_unit"])
        prop.SetInterpolationTypeToLinear()
        prop.IndependentComponentsOn()
        sh = s["shading"]
        if sh:
            prop.ShadeOn()
            prop.SetAmbient(sh["ambient"])
            prop.SetDiffuse(sh["diffuse"])
            prop.SetSpecular(sh["specular"])
            prop.SetSpecularPower(sh["shininess"] / 4.0)  # Phong lobe ~ Blinn-Phong's (VTK_LIMITS)
        else:
            prop.ShadeOff()

        mapper = vtk.vtkGPUVolumeRayCastMapper()
        mapper.SetInputData(image)
        mapper.SetBlendModeToComposite()
        mapper.AutoAdjustSampleDistancesOff()
        mapper.LockSampleDistanceToInputSpacingOff()
        mapper.SetSampleDistance(self.step_of(s))
        mapper.SetImageSampleDistance(1.0)
        mapper.SetUseJittering(0)
        self.mapper = mapper

        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)

        ren = vtk.vtkRenderer()
        ren.SetBackground(*s["background"])
        ren.AddVolume(volume)
        ren.TwoSidedLightingOn()
        if sh and sh["light_dir"]:
            ren.AutomaticLightCreationOff()
            d = sh["light_dir"]
            light = vtk.vtkLight()
            light.SetLightTypeToSceneLight()
            light.PositionalOff()
            light.SetFocalPoint(0.0, 0.0, 0.0)
            light.SetPosition(-d[0], -d[1], -d[2])  # light_dir points from the light into the scene
            light.SetAmbientColor(1.0, 1.0, 1.0)  # VTK's scene lights give ambient per light
            light.SetDiffuseColor(1.0, 1.0, 1.0)
            light.SetSpecularColor(1.0, 1.0, 1.0)
            light.SetIntensity(1.0)
            ren.AddLight(light)
        cam = vtk.vtkCamera()  # our own: an automatic one is reset to frame the volume
        ren.SetActiveCamera(cam)
        cam.SetPosition(*s["eye"])
        cam.SetFocalPoint(*s["target"])
        cam.SetViewUp(*s["up"])
        if s["orthographic"]:
            cam.ParallelProjectionOn()
            cam.SetParallelScale(s["ortho_height"] / 2.0)
        else:
            cam.ParallelProjectionOff()
            cam.SetViewAngle(s["fov_y"])
        cam.UseHorizontalViewAngleOff()
        corners = [(sx * h[0], sy * h[1], sz * h[2]) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        far = max(math.dist(s["eye"], c) for c in corners) * 1.5 + 1.0
        near = max(far * 1e-5, min(math.dist(s["eye"], c) for c in corners) - 2.0 * max(h))
        cam.SetClippingRange(near, far)
        self.ren = ren

        win = vtk.vtkRenderWindow()
        win.SetOffScreenRendering(1)
        win.SetMultiSamples(0)
        win.SetAlphaBitPlanes(1)
        win.AddRenderer(ren)
        win.SetSize(self.w, self.h)
        self.win = win
        self.render()
        if not mapper.IsRenderSupported(win, prop):
            raise Skip("VTK's GPU ray cast mapper is not supported by this OpenGL; nothing compared")
        if tuple(win.GetSize()) != (self.w, self.h):
            raise Fail(f"VTK made a {win.GetSize()} window, not {self.w}x{self.h}")
        cam.SetClippingRange(near, far)  # in case a render reset it

    def step_of(self, s):
        if s["step"] is not None:
            return s["step"]
        # slices = N for ray casters: the box diagonal over N (docs/MODEL.md "Where we chose").
        return 2.0 * math.sqrt(sum(v * v for v in self.half)) / s["slices"]

    def render(self):
        self.win.Render()
        self.win.WaitForCompletion()

    def time_block(self, warmup, frames):
        for _ in range(warmup):
            self.render()
        times = []
        for _ in range(frames):
            t0 = time.perf_counter()
            self.win.Render()
            self.win.WaitForCompletion()
            times.append((time.perf_counter() - t0) * 1e3)
        return times

    def gl_renderer(self):
        for line in (self.win.ReportCapabilities() or "").splitlines():
            if "renderer string" in line.lower():
                return line.split(":", 1)[1].strip()
        return "unknown OpenGL renderer"

    def save(self, pfm_path, png_path):
        vtk = self.vtk
        self.render()
        arr = vtk.vtkFloatArray()
        ok = self.win.GetRGBAPixelData(0, 0, self.w - 1, self.h - 1, 0, arr)
        if not ok or arr.GetNumberOfTuples() != self.w * self.h:
            arr = vtk.vtkFloatArray()
            ok = self.win.GetRGBAPixelData(0, 0, self.w - 1, self.h - 1, 1, arr)
        if not ok or arr.GetNumberOfTuples() != self.w * self.h:
            raise Fail("VTK's float readback (GetRGBAPixelData) failed")
        n = self.w * self.h
        rgb = []
        for p in range(n):  # VTK's rows go bottom-up, as PFM's do
            rgb += (arr.GetValue(4 * p), arr.GetValue(4 * p + 1), arr.GetValue(4 * p + 2))
        write_pfm(pfm_path, self.w, self.h, rgb)
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(self.win)
        grab.SetInputBufferTypeToRGB()
        grab.ReadFrontBufferOff()
        grab.ShouldRerenderOff()  # the frame just read back, not another
        grab.Update()
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(png_path)
        writer.SetInputConnection(grab.GetOutputPort())
        writer.Write()


# --------------------------------------------------------------------------------------------
# The comparison
# --------------------------------------------------------------------------------------------


def spread(values):
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def main(argv=None):
    ap = argparse.ArgumentParser(
        prog="vtk_compare.py",
        description="Time and check VTK's GPU ray caster against dvr on one scene "
        "(interleaved rounds; errors against dvr's CPU reference).",
    )
    ap.add_argument("scene", help="scene file (TOML) whose volume is a file (not synthetic)")
    ap.add_argument("--dvr", default=DEFAULT_DVR, help="dvr binary (default: %(default)s)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default 5)")
    ap.add_argument("--frames", type=int, default=5, help="timed frames per block (default 5)")
    ap.add_argument("--warmup", type=int, default=2, help="untimed frames per block (default 2)")
    ap.add_argument("--width", type=int, help="image width (default: the scene's)")
    ap.add_argument("--height", type=int, help="image height (default: the scene's)")
    ap.add_argument("--method", help="dvr's method (default: the scene's); raycast is VTK's peer")
    ap.add_argument("--step", type=float, help="sampling distance for both (default: the scene's)")
    ap.add_argument("--dvr-time", choices=("gpu", "wall"), default="gpu",
                    help="dvr's per-frame time: gpu_ms (timestamps, default) or wall_ms (submit to fence)")
    ap.add_argument("--out", help="directory for images and the cached reference (default: a new temp dir)")
    ap.add_argument("--json", action="store_true", help="end with one JSON object on one line")
    args = ap.parse_args(argv)

    try:
        for name in ("rounds", "frames"):
            if getattr(args, name) < 1:
                raise Fail(f"--{name} must be at least 1")
        if args.warmup < 0:
            raise Fail("--warmup must not be negative")
        for name in ("width", "height"):
            if getattr(args, name) is not None and not 1 <= getattr(args, name) <= 16384:
                raise Fail(f"--{name} must be in [1, 16384]")
        if args.step is not None and not (math.isfinite(args.step) and args.step > 0):
            raise Fail("--step must be positive")
        if not os.path.isfile(args.scene):
            raise Fail(f"{args.scene}: no such scene file")
        if tomllib is None:
            raise Fail("needs Python 3.11 or newer (tomllib)")
        scene = load_scene(args.scene, args)
        vtk = import_vtk()
        dvr = os.path.abspath(args.dvr)
        if not (os.path.isfile(dvr) and os.access(dvr, os.X_OK)):
            raise Fail(f"{dvr}: no dvr binary (build it: cargo build --release --features cli)")
        return compare_scene(vtk, dvr, scene, args)
    except Skip as e:
        print(f"{PROG}: {e}", flush=True)
        return 0
    except Fail as e:
        note(str(e))
        return 2
    except KeyboardInterrupt:
        note("interrupted")
        return 130


def compare_scene(vtk, dvr, s, args):
    out = os.path.abspath(args.out) if args.out else tempfile.mkdtemp(prefix="vtk_compare_")
    os.makedirs(out, exist_ok=True)
    note(f"output directory: {out}")
    vol = read_volume(s["volume"])
    note(f"volume {s['volume']}: {vol['dims'][0]}x{vol['dims'][1]}x{vol['dims'][2]} {vol['dtype']}, "
         f"spacing {vol['spacing']}, box half-extent {[round(v, 6) for v in half_extent(vol)]}")
    vs = VtkScene(vtk, s, vol)
    step = vs.step_of(s)
    note(f"VTK {vtk.vtkVersion.GetVTKVersion()} on {vs.gl_renderer()}, window {vs.window}, step {step:g}")

    # Images first (the reference is cached; dvr's image at the same method and size).
    ref = reference(dvr, s, args, out)
    dvr_exr, dvr_png = os.path.join(out, "dvr.exr"), os.path.join(out, "dvr.png")
    run_dvr(dvr, ["render", s["path"], "-o", dvr_png, "--exr", dvr_exr] + method_args(args)
            + size_args(s) + step_args(s, args), "dvr render")
    vtk_pfm, vtk_png = os.path.join(out, "vtk.pfm"), os.path.join(out, "vtk.png")
    vs.save(vtk_pfm, vtk_png)

    # RGB only for both: the reference and dvr's image as PFMs (each checked against its EXR).
    rgb_only = True
    try:
        pfms = []
        for exr in (ref, dvr_exr):
            pfm = exr[:-4] + ".rgb.pfm"
            w, h, rgb = exr_to_rgb(exr)
            write_pfm(pfm, w, h, rgb)
            if compare(dvr, pfm, exr)[1] != 0.0:
                raise ValueError(f"{pfm} differs from {exr}")
            pfms.append(pfm)
        ref_cmp, dvr_cmp = pfms
    except (ValueError, KeyError, IndexError, struct.error, zlib.error, OSError) as e:
        note(f"cannot convert the EXRs to RGB PFMs ({e}); dvr's error includes alpha")
        rgb_only = False
        ref_cmp, dvr_cmp = ref, dvr_exr
    vtk_err = compare(dvr, vtk_pfm, ref_cmp)
    dvr_err = compare(dvr, dvr_cmp, ref_cmp)

    # Interleaved timing rounds.
    key = "gpu_ms_median" if args.dvr_time == "gpu" else "wall_ms_median"
    vtk_rounds, dvr_rounds, ratios, bench = [], [], [], {}
    for r in range(args.rounds):
        times = vs.time_block(args.warmup, args.frames)
        v = statistics.median(times)
        bench = dvr_bench(dvr, s, args)
        d = float(bench[key])
        vtk_rounds.append(v)
        dvr_rounds.append(d)
        ratios.append(v / d if d > 0 else float("inf"))
        note(f"round {r + 1}/{args.rounds}: VTK {v:.3f} ms (frames {', '.join(f'{t:.2f}' for t in times)}), "
             f"dvr {bench.get('method')} {d:.3f} ms ({key}; wall {bench.get('wall_ms_median', float('nan')):.3f}), "
             f"VTK/dvr {ratios[-1]:.2f}")

    vt, dt, rt = spread(vtk_rounds), spread(dvr_rounds), spread(ratios)
    method = bench.get("method", args.method or s["method"])
    size = f"{s['width']}x{s['height']}"
    print()
    print("What VTK cannot match exactly:")
    for item in VTK_LIMITS:
        print(f"- {item}")
    if not rgb_only:
        print("- this run: dvr's error includes alpha (its EXR could not be converted to RGB).")
    print()
    print(f"VTK {vtk.vtkVersion.GetVTKVersion()}, vtkGPUVolumeRayCastMapper on {vs.gl_renderer()}; "
          f"dvr {method} on {bench.get('device', '?')}; LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'unset')}; "
          f"images in {out}")
    print()
    print(f"| scene | size | step | VTK ms | dvr {method} ms ({args.dvr_time}) | VTK/dvr | VTK rmse / max | dvr rmse / max | rounds |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(f"| {s['stem']} | {size} | {step:g} "
          f"| {vt['median']:.2f} ({vt['min']:.2f}..{vt['max']:.2f}) "
          f"| {dt['median']:.2f} ({dt['min']:.2f}..{dt['max']:.2f}) "
          f"| {rt['median']:.2f} ({rt['min']:.2f}..{rt['max']:.2f}) "
          f"| {vtk_err[0]:.2e} / {vtk_err[1]:.2e} | {dvr_err[0]:.2e} / {dvr_err[1]:.2e} "
          f"| {args.rounds} x {args.frames} (+{args.warmup}) |")
    if args.json:
        print(json.dumps({
            "scene": s["path"], "width": s["width"], "height": s["height"], "step": step,
            "dvr_method": method, "dvr_device": bench.get("device"), "dvr_time": key,
            "vtk_version": vtk.vtkVersion.GetVTKVersion(), "vtk_renderer": vs.gl_renderer(),
            "rounds": args.rounds, "frames": args.frames, "warmup": args.warmup,
            "vtk_ms": vt, "dvr_ms": dt, "ratio_vtk_over_dvr": rt,
            "vtk_ms_rounds": vtk_rounds, "dvr_ms_rounds": dvr_rounds, "ratio_rounds": ratios,
            "vtk_error": {"rmse": vtk_err[0], "max_abs": vtk_err[1]},
            "dvr_error": {"rmse": dvr_err[0], "max_abs": dvr_err[1]},
            "error_channels": "rgb" if rgb_only else "vtk rgb, dvr rgba",
            "out": out, "vtk_limits": VTK_LIMITS,
        }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
