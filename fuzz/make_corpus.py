#!/usr/bin/env python3
"""Writes the synthetic seed inputs of the fuzz targets into fuzz/corpus/<target>/ (or OUTDIR/<target>/).

Everything here is made up: tiny 4x3x2 images, hand-written seeds, configs and manifests, a three-slice DICOM series
written tag by tag, stage state payloads in the layout of pipeline/stage_state.cpp. No patient data.
usage: fuzz/make_corpus.py [OUTDIR]   (default: the corpus folder next to this script; files are overwritten)
"""
import gzip
import json
import os
import struct
import sys
import zlib

OUT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def put(target, name, data):
    folder = os.path.join(OUT, target)
    os.makedirs(folder, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(folder, name), "wb") as f:
        f.write(data)


# A 4 x 3 x 2 CT-like volume (HU), i fastest.
SIZE = (4, 3, 2)
VOXELS = [-1000 + 37 * n for n in range(SIZE[0] * SIZE[1] * SIZE[2])]
INT16 = struct.pack("<%dh" % len(VOXELS), *VOXELS)
FLOAT32 = struct.pack("<%df" % len(VOXELS), *[float(v) for v in VOXELS])
UINT8 = bytes(n * 10 % 256 for n in range(len(VOXELS)))

# ----------------------------------------------------------------------------------------------------------- seeds

def markups(nodes):
    return json.dumps({"@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/"
                                  "Resources/Schema/markups-schema-v1.0.3.json#", "markups": nodes}, indent=1)


def point(label, pos, status="defined"):
    return {"id": label, "label": label, "position": pos, "positionStatus": status}


put("seeds_markups", "lps_one_node.mrk.json", markups([{
    "type": "Fiducial", "coordinateSystem": "LPS", "coordinateUnits": "mm", "name": "liver_seeds",
    "controlPoints": [point("1", [-95.0, -167.3, 394.3]), point("2", [-80.5, -150.0, 400.0])]}]))
put("seeds_markups", "ras_two_nodes.mrk.json", markups([
    {"type": "Fiducial", "coordinateSystem": "RAS", "name": "spleen",
     "controlPoints": [point("a", [95.0, 167.3, 394.3]), point("b", [1, 2, 3], "undefined")]},
    {"type": "Fiducial", "coordinateSystem": "ras", "name": "kidney_left_seeds",
     "controlPoints": [{"position": [1e2, -2.5e1, 3]}]}]))
put("seeds_markups", "no_points.mrk.json", markups([{"type": "Fiducial", "name": "x", "controlPoints": []}, 7]))
put("seeds_markups", "minimal.json", '{"markups":[{"controlPoints":[{"position":[0,0,0]}]}]}')

put("seeds_csv", "organ_xyz.csv", "organ,x,y,z\nliver,-95.0,-167.3,394.3\nliver,-80.5,-150,400\nspleen,95,167,394\n")
put("seeds_csv", "frame_comment.csv",
    "# seeds exported by hand\n# frame: RAS\norgan,label,x,y,z,frame\nliver,p1,95,167.3,394.3,\n"
    "kidney,p2,1e1,-2,3,LPS\n\r\n")
put("seeds_csv", "reordered.csv", "z , y , x , organ\n1,2,3,aorta\n4,5,6,aorta\n")

put("seed_arg", "plain.txt", "liver:-95.0,-167.3,394.3")
put("seed_arg", "spaces.txt", " kidney_left : 1e2 , -0 , 0.5 ")
put("seed_arg", "exponent.txt", "aorta:-1.5E+01,2e-3,+7")

# ----------------------------------------------------------------------------------------------------------- config

put("config", "nested.json", json.dumps({
    "preprocess": {"smooth": {"iterations": 3, "method": "curvature"}, "crop": {"margin_mm": 40.0}},
    "segment": {"sphere": {"side": 16}}, "ingest": {"modality": "CT"}, "tetrahedralize": {"target_edge_mm": 3, "multi_organ": "separate"}},
    indent=1))
put("config", "dotted_comments.json",
    '// a comment\n{"preprocess.smooth.iterations": 5, /* block */ "ingest.series_uid": "1.2.3",\n'
    ' "limits.max_memory_mb": 2048, "export.surface_frame": "RAS", "output.write_previews": true}\n')
put("config", "overrides.txt",
    "preprocess.smooth.iterations=3\ningest.modality=MR\npreprocess.crop.enabled=off\n"
    "segment.features_profile=thesis\npreprocess.smooth.conductance=0.5\ningest.max_gantry_tilt_deg=1e1\n")

# ----------------------------------------------------------------------------------------------------------- manifest

put("batch_manifest", "full.json", json.dumps({
    "psmesh_manifest_version": 1, "output_root": "assets",
    "defaults": {"config": ["fast.json"], "set": ["tetrahedralize.target_edge_mm=3"], "seed_frame": "LPS"},
    "exams": [
        {"name": "case01", "exam": "case01/image.nii.gz", "seeds": ["case01/liver_seeds.mrk.json"],
         "organ": "liver", "series": "1.2.3", "config": ["extra.json"], "set": ["segment.sphere.side=16"],
         "output": "assets/case01"},
        {"name": "case02", "exam": "/data/case02", "seed": ["liver:-95,-167.3,394.3", "spleen:1,2,3"]}]}, indent=1))
put("batch_manifest", "ras_minimal.json",
    '{"psmesh_manifest_version":1,"defaults":{"seed_frame":"RAS"},"exams":[{"name":"a.b-c_1","exam":"x.nrrd",'
    '"seed":["k:0,0,0"]}]}')
put("batch_manifest", "nested_outputs.json",
    '{"psmesh_manifest_version":1,"output_root":"out/","exams":[{"name":"a","exam":"a.nii","seeds":["a.csv"],'
    '"output":"out/a"},{"name":"b","exam":"out/a/b.nii","seeds":["b.csv"],"output":"other/b/"}]}')

# ----------------------------------------------------------------------------------------------------------- NIfTI


def nifti(datatype, bitpix, data, pixdim=(1.0, 1.5, 2.0), dims=SIZE, sform=False, slope=0.0):
    h = bytearray(348)
    struct.pack_into("<i", h, 0, 348)
    d = [len(dims)] + list(dims) + [1] * (7 - len(dims))
    struct.pack_into("<8h", h, 40, *d)
    struct.pack_into("<hh", h, 70, datatype, bitpix)
    struct.pack_into("<8f", h, 76, 1.0, *pixdim, 1.0, 1.0, 1.0, 1.0)
    struct.pack_into("<fff", h, 108, 352.0, slope, 0.0)
    h[123] = 2 | 8  # xyzt_units: mm, s
    if sform:
        struct.pack_into("<hh", h, 252, 0, 1)
        struct.pack_into("<12f", h, 280, -pixdim[0], 0, 0, 10.0, 0, -pixdim[1], 0, 20.0, 0, 0, pixdim[2], -30.0)
    else:
        struct.pack_into("<hh", h, 252, 1, 0)
        struct.pack_into("<6f", h, 256, 0.0, 0.0, 1.0, 5.0, -5.0, 12.5)  # quaternion b, c, d (180 deg), offsets
    h[344:348] = b"n+1\0"
    return bytes(h) + b"\0\0\0\0" + data


put("exam_nifti", "int16_qform.nii", nifti(4, 16, INT16))
put("exam_nifti", "float32_sform.nii", nifti(16, 32, FLOAT32, sform=True))
put("exam_nifti", "uint8_scaled.nii", nifti(2, 8, UINT8, slope=2.0))
put("exam_nifti", "int16_qform.nii.gz", gzip.compress(nifti(4, 16, INT16), mtime=0))

# ----------------------------------------------------------------------------------------------------------- NRRD

NRRD_HEAD = ("NRRD0004\n# synthetic\ntype: {type}\ndimension: 3\nspace: left-posterior-superior\nsizes: 4 3 2\n"
             "space directions: (1,0,0) (0,1.5,0) (0,0,2)\nkinds: domain domain domain\nendian: little\n"
             "encoding: {enc}\nspace origin: (10,-20,30.5)\n")
put("exam_nrrd", "short_raw.nrrd", (NRRD_HEAD.format(type="short", enc="raw") + "\n").encode() + INT16)
put("exam_nrrd", "float_gzip.nrrd", (NRRD_HEAD.format(type="float", enc="gzip") + "\n").encode() +
    gzip.compress(FLOAT32, mtime=0))
put("exam_nrrd", "uchar_ascii.nrrd", (NRRD_HEAD.format(type="uchar", enc="ascii") + "\n").encode() +
    " ".join(str(v) for v in UINT8).encode() + b"\n")
put("exam_nrrd", "spacings.nrrd", b"NRRD0004\ntype: int16\ndimension: 3\nsizes: 4 3 2\nspacings: 0.5 0.5 3\n"
    b"endian: little\nencoding: raw\n\n" + INT16)
put("exam_nrrd", "detached.nhdr", (NRRD_HEAD.format(type="short", enc="raw") + "data file: exam.raw\n\n").encode() +
    INT16)

# ----------------------------------------------------------------------------------------------------------- MetaImage

def mha(element_type, data, compressed=False, data_file="LOCAL"):
    h = ["ObjectType = Image", "NDims = 3", "BinaryData = True", "BinaryDataByteOrderMSB = False",
         "CompressedData = %s" % ("True" if compressed else "False")]
    if compressed:
        data = zlib.compress(data)
        h.append("CompressedDataSize = %d" % len(data))
    h += ["TransformMatrix = 1 0 0 0 0 -1 0 1 0", "Offset = 10 -20 30.5", "CenterOfRotation = 0 0 0",
          "AnatomicalOrientation = RAI", "ElementSpacing = 1 1.5 2", "DimSize = 4 3 2",
          "ElementType = %s" % element_type, "ElementDataFile = %s" % data_file]
    return ("\n".join(h) + "\n").encode() + data


put("exam_mha", "short_local.mha", mha("MET_SHORT", INT16))
put("exam_mha", "float_compressed.mha", mha("MET_FLOAT", FLOAT32, compressed=True))
put("exam_mha", "uchar_local.mha", mha("MET_UCHAR", UINT8))
put("exam_mha", "detached.mhd", mha("MET_SHORT", INT16, data_file="exam.raw"))

# ----------------------------------------------------------------------------------------------------------- DICOM

SEPARATOR = b"PSMESH-FUZZ-NEXT-FILE"  # fuzz_exam_dicom.cpp: one input, several files
LONG_VR = {b"OB", b"OW", b"OF", b"SQ", b"UT", b"UN"}


def element(group, elem, vr, value, explicit=True):
    if isinstance(value, str):
        value = value.encode()
        if len(value) % 2:
            value += b"\0" if vr == b"UI" else b" "
    tag = struct.pack("<HH", group, elem)
    if not explicit:
        return tag + struct.pack("<I", len(value)) + value
    if vr in LONG_VR:
        return tag + vr + b"\0\0" + struct.pack("<I", len(value)) + value
    return tag + vr + struct.pack("<H", len(value)) + value


def us(v):
    return struct.pack("<H", v)


def dicom_slice(z, instance, explicit=True, modality="CT", series="1.2.826.0.1.3680043.2.1125.77.1"):
    syntax = "1.2.840.10008.1.2.1" if explicit else "1.2.840.10008.1.2"
    sop = "1.2.826.0.1.3680043.2.1125.77.2.%d" % instance
    meta_body = (element(0x0002, 0x0001, b"OB", b"\0\1") +
                 element(0x0002, 0x0002, b"UI", "1.2.840.10008.5.1.4.1.1.2") +
                 element(0x0002, 0x0003, b"UI", sop) +
                 element(0x0002, 0x0010, b"UI", syntax) +
                 element(0x0002, 0x0012, b"UI", "1.2.826.0.1.3680043.2.1125.77"))
    meta = element(0x0002, 0x0000, b"UL", struct.pack("<I", len(meta_body))) + meta_body
    rows, cols = 3, 4
    pixels = struct.pack("<%dh" % (rows * cols), *[100 * instance + n for n in range(rows * cols)])
    e = lambda g, el, vr, v: element(g, el, vr, v, explicit)  # noqa: E731
    ds = (e(0x0008, 0x0016, b"UI", "1.2.840.10008.5.1.4.1.1.2") + e(0x0008, 0x0018, b"UI", sop) +
          e(0x0008, 0x0060, b"CS", modality) + e(0x0008, 0x0070, b"LO", "SYNTHETIC") +
          e(0x0008, 0x103E, b"LO", "fuzz seed") + e(0x0010, 0x0020, b"LO", "NOBODY") +
          e(0x0020, 0x000D, b"UI", "1.2.826.0.1.3680043.2.1125.77.3") + e(0x0020, 0x000E, b"UI", series) +
          e(0x0020, 0x0013, b"IS", str(instance)) + e(0x0020, 0x0032, b"DS", "-10\\20.5\\%g" % z) +
          e(0x0020, 0x0037, b"DS", "1\\0\\0\\0\\1\\0") + e(0x0028, 0x0002, b"US", us(1)) +
          e(0x0028, 0x0004, b"CS", "MONOCHROME2") + e(0x0028, 0x0010, b"US", us(rows)) +
          e(0x0028, 0x0011, b"US", us(cols)) + e(0x0028, 0x0030, b"DS", "0.7\\0.8") +
          e(0x0028, 0x0100, b"US", us(16)) + e(0x0028, 0x0101, b"US", us(16)) + e(0x0028, 0x0102, b"US", us(15)) +
          e(0x0028, 0x0103, b"US", us(1)) + e(0x0028, 0x1052, b"DS", "-1024") + e(0x0028, 0x1053, b"DS", "1") +
          e(0x7FE0, 0x0010, b"OW", pixels))
    return b"\0" * 128 + b"DICM" + meta + ds


put("exam_dicom", "one_slice.dcm", dicom_slice(0.0, 1))
put("exam_dicom", "three_slices.bin", SEPARATOR.join(dicom_slice(2.5 * k, k + 1) for k in range(3)))
put("exam_dicom", "two_slices_implicit.bin", SEPARATOR.join(dicom_slice(3.0 * k, k + 1, explicit=False)
                                                            for k in range(2)))
put("exam_dicom", "two_slices_mr.bin", SEPARATOR.join(dicom_slice(-1.0 * k, k + 1, modality="MR") for k in range(2)))

# ----------------------------------------------------------------------------------------------------------- state

STAGES = ["ingest", "preprocess", "segment", "assemble", "tetrahedralize", "export"]


def u64(v):
    return struct.pack("<Q", v)


def s(text):
    return u64(len(text)) + text.encode()


def vecs(points):
    return u64(len(points)) + b"".join(struct.pack("<3d", *p) for p in points)


def ints(items, n):
    return u64(len(items)) + b"".join(struct.pack("<%di" % n, *i) for i in items)


def grid(size, origin=(0, 0, 0), spacing=(1, 1.5, 2)):
    return struct.pack("<3q", *size) + struct.pack("<3d", *origin) + struct.pack("<3d", *spacing) + \
        struct.pack("<9d", 1, 0, 0, 0, 1, 0, 0, 0, 1)


def state_file(stage, payload, key="fuzz-key"):
    """The whole file, as pipeline/stage_state_codec.cpp writes it (raw mode of fuzz_stage_state)."""
    compressed = zlib.compress(payload, 1)
    total = 16 + 8 + 8 + 4 + 4 + 8 + len(stage) + 8 + len(key) + 4
    h = b"PSMSTATE" + struct.pack("<II", 2, total) + u64(len(payload)) + u64(len(compressed)) + \
        struct.pack("<II", zlib.crc32(payload), zlib.crc32(compressed)) + s(stage) + s(key)
    return h + struct.pack("<I", zlib.crc32(h)) + compressed


def state(name, stage, payload):
    index = STAGES.index(stage)
    put("stage_state", name + ".framed", bytes([index]) + payload)
    put("stage_state", name + ".raw", bytes([index | 8]) + state_file(stage, payload))


square = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
tetra = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
state("assemble_one_surface", "assemble",
      u64(1) + s("liver") + vecs(tetra) + ints([(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)], 3))
state("tetrahedralize_one_tet", "tetrahedralize",
      u64(1) + vecs(tetra) + ints([(0, 1, 2, 3)], 4) + u64(1) + struct.pack("<i", 0) + u64(1) + s("liver"))
seeds = u64(1) + s("liver") + u64(2) + s("1") + struct.pack("<3d", -95, -167.3, 394.3) + s("2") + \
    struct.pack("<3d", 1, 2, 3) + s("seeds.mrk.json")
exam_info = b"".join([s("exam.nii"), s("nifti"), bytes([1]), s("option"), s("int16"), struct.pack("<dd", 1, 0),
                      s(""), s(""), s(""), s(""), s(""), struct.pack("<q", 1)])
state("ingest_exam_seeds", "ingest",
      bytes([1, 0]) + grid(SIZE) + u64(len(VOXELS)) + FLOAT32 + exam_info + seeds)
state("ingest_shuffled", "ingest",
      bytes([1, 1]) + grid((2, 1, 1)) + u64(2) + bytes([0, 0, 0, 0, 0x80, 0x80, 0x3f, 0x3f]) + exam_info + u64(0))
state("preprocess_work_volume", "preprocess",
      bytes([1, 0]) + grid((2, 2, 1)) + u64(4) + struct.pack("<4f", 1, 2, 3, 4) + struct.pack("<6q", 0, 0, 0, 2, 2, 1))
mask = grid((2, 1, 1)) + u64(2) + bytes([0, 1])
state("segment_masks_only", "segment", u64(1) + s("liver") + bytes([0]) + u64(1) + mask + u64(0))
sphere = struct.pack("<i", 1) + vecs(tetra[:3]) + ints([(1, 2, 1, 2), (0, 2, 0, 2), (0, 1, 0, 1)], 4) + \
    ints([(0, 1, 2)], 3) + u64(1) + ints([(0,), (1,), (2,)], 1) + \
    ints([(0, 0, -1, -1), (0, 1, -1, -1), (0, 2, -1, -1)], 4)
mesh = struct.pack("<iid", 0, 0, 5.0) + vecs(tetra[:3]) + u64(3) + bytes([0, 0, 0])
deform = sphere + u64(1) + mesh + u64(0) + u64(0) + u64(0) + bytes([1]) + struct.pack("<i", 3) + bytes([0]) + \
    struct.pack("<dd", 0.005, 0.5)
state("segment_deform_result", "segment",
      u64(1) + s("liver") + bytes([1]) + deform + u64(0) + u64(1) + struct.pack("<i", 0) + u64(1) + vecs(tetra[:3]))
state("export_empty", "export", b"")
print("corpus written to", OUT)
