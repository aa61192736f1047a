#!/usr/bin/env bash
# Extra seed inputs for longer fuzzing runs, derived at run time from the real cases of ../shared/data (never copied
# into the repository: see ../shared/data/README.md). Writes OUTDIR/<target>/ for fuzz/run_fuzz.sh (EXTRA_SEEDS=OUTDIR):
#   seeds_markups  the cases' *_seeds.mrk.json files as they are
#   exam_nifti     each image/mask header (qform/sform, datatype, scaling as published) with its grid cut down to at
#                  most 8 x 8 x 2 voxels and the first voxels of the file as data; plain and gzip
#   exam_dicom     the real vendor headers of three slices of the DICOM series (private tags, sequences) with the
#                  JPEG 2000 pixel data replaced by 4 x 4 uncompressed int16 pixels, joined with the target's separator
# usage: fuzz/seed_from_shared_data.sh OUTDIR [DATA_DIR]   (DATA_DIR default: $PSMESH_DATA, else ../shared/data)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="${1:?usage: seed_from_shared_data.sh OUTDIR [DATA_DIR]}"
data="${2:-${PSMESH_DATA:-$here/../../shared/data}}"
if [ ! -d "$data" ]; then
  echo "seed_from_shared_data.sh: no data folder $data (pass DATA_DIR or set PSMESH_DATA)" >&2
  exit 1
fi
mkdir -p "$out"
python3 - "$out" "$data" <<'EOF'
import glob, gzip, os, shutil, struct, sys

out, data = sys.argv[1], sys.argv[2]


def folder(target):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    return d


count = {}


def note(target):
    count[target] = count.get(target, 0) + 1


for f in sorted(glob.glob(os.path.join(data, "*", "*.mrk.json"))):
    shutil.copy(f, os.path.join(folder("seeds_markups"), os.path.basename(os.path.dirname(f)) + "_" +
                                os.path.basename(f)))
    note("seeds_markups")

BYTES = {2: 1, 4: 2, 8: 4, 16: 4, 64: 8, 256: 1, 512: 2, 768: 4}
for f in sorted(glob.glob(os.path.join(data, "*", "*.nii.gz"))):
    with gzip.open(f, "rb") as g:
        raw = g.read(352 + 8 * 8 * 2 * 8)
    if len(raw) < 352 or struct.unpack_from("<i", raw, 0)[0] != 348:
        continue
    h = bytearray(raw[:352])
    dims = list(struct.unpack_from("<8h", h, 40))
    new = [min(dims[1], 8), min(dims[2], 8), min(dims[3], 2)] if dims[0] >= 3 else dims[1:4]
    dims[1:4] = new
    struct.pack_into("<8h", h, 40, *dims)
    struct.pack_into("<f", h, 108, 352.0)
    datatype = struct.unpack_from("<h", h, 70)[0]
    n = new[0] * new[1] * new[2] * BYTES.get(datatype, 2)
    body = bytes(h) + raw[352:352 + n]
    name = os.path.basename(os.path.dirname(f)) + "_" + os.path.basename(f)[:-len(".nii.gz")]
    with open(os.path.join(folder("exam_nifti"), name + ".nii"), "wb") as o:
        o.write(body)
    with open(os.path.join(folder("exam_nifti"), name + ".nii.gz"), "wb") as o:
        o.write(gzip.compress(body, mtime=0))
    note("exam_nifti")

# DICOM (explicit VR little endian datasets, which JPEG transfer syntaxes use): copy every element but the pixel data.
LONG = {b"OB", b"OW", b"OF", b"OD", b"OL", b"SQ", b"UT", b"UN", b"UC", b"UR"}


def skip_undefined(buf, pos):
    """Position after the sequence/item delimiter matching an undefined length starting at pos."""
    depth = 1
    while pos + 8 <= len(buf) and depth:
        group, elem = struct.unpack_from("<HH", buf, pos)
        if group == 0xFFFE:
            length = struct.unpack_from("<I", buf, pos + 4)[0]
            pos += 8
            if elem in (0xE0DD, 0xE00D):
                depth -= 1
            elif length == 0xFFFFFFFF:
                depth += 1
            elif elem == 0xE000:
                pos += length  # defined-length item
            continue
        vr = bytes(buf[pos + 4:pos + 6])
        if vr in LONG:
            length = struct.unpack_from("<I", buf, pos + 8)[0]
            pos += 12
        else:
            length = struct.unpack_from("<H", buf, pos + 6)[0]
            pos += 8
        if length == 0xFFFFFFFF:
            depth += 1
        else:
            pos += length
    return pos


def header_only(path):
    buf = open(path, "rb").read()
    if buf[128:132] != b"DICM":
        return None
    pos, meta, ds = 132, b"", b""
    while pos + 8 <= len(buf):
        start = pos
        group, elem = struct.unpack_from("<HH", buf, pos)
        vr = bytes(buf[pos + 4:pos + 6])
        if vr in LONG:
            length = struct.unpack_from("<I", buf, pos + 8)[0]
            pos += 12
        else:
            length = struct.unpack_from("<H", buf, pos + 6)[0]
            pos += 8
        end = skip_undefined(buf, pos) if length == 0xFFFFFFFF else pos + length
        if (group, elem) == (0x7FE0, 0x0010):
            break
        element = bytes(buf[start:end])
        if group == 0x0002:
            if elem == 0x0000:
                pass
            elif elem == 0x0010:
                meta += struct.pack("<HH", 2, 0x10) + b"UI" + struct.pack("<H", 20) + b"1.2.840.10008.1.2.1\0"
            else:
                meta += element
        elif (group, elem) in ((0x0028, 0x0010), (0x0028, 0x0011)):
            ds += struct.pack("<HH", group, elem) + b"US" + struct.pack("<HH", 2, 4)
        else:
            ds += element
        pos = end
    meta = struct.pack("<HH", 2, 0) + b"UL" + struct.pack("<HI", 4, len(meta)) + meta
    pixels = struct.pack("<16h", *range(16))
    return b"\0" * 128 + b"DICM" + meta + ds + struct.pack("<HH", 0x7FE0, 0x10) + b"OW\0\0" + \
        struct.pack("<I", len(pixels)) + pixels


for series in sorted(glob.glob(os.path.join(data, "*", "series"))):
    files = sorted(glob.glob(os.path.join(series, "*")))[:3]
    slices = [s for s in (header_only(f) for f in files) if s]
    if not slices:
        continue
    name = os.path.basename(os.path.dirname(series))
    with open(os.path.join(folder("exam_dicom"), name + "_three_slices.bin"), "wb") as o:
        o.write(b"PSMESH-FUZZ-NEXT-FILE".join(slices))
    with open(os.path.join(folder("exam_dicom"), name + "_one_slice.dcm"), "wb") as o:
        o.write(slices[0])
    note("exam_dicom")

for target, n in sorted(count.items()):
    print("%-14s %d inputs from %s" % (target, n, data))
EOF
