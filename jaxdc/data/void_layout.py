"""The names of the VOID release layout: its folders and list files, for the writer and the reader.

One density root holds

    <root>/data/<seq>/<kind>/<ts>.png      kind: image, sparse_depth, validity_map, ground_truth
    <root>/data/<seq>/absolute_pose/<ts>.txt
    <root>/data/<seq>/K.txt
    <root>/<split>_<kind>.txt              one list per kind (and `intrinsics`), parallel line by line

`jaxdc.data.synth` writes it (with extra sparse variants in `<kind>_<variant>` folders and
`<split>_<kind>_<variant>.txt` lists); `jaxdc.data.void` reads it. Both take every name from here.
"""

from __future__ import annotations

DATA_FOLDER = "data"  # <root>/data/<seq>/...
IMAGE = "image"  # 8-bit RGB PNGs
SPARSE_DEPTH = "sparse_depth"  # 16-bit PNGs, metres * 256, 0 = no value
VALIDITY_MAP = "validity_map"  # 16-bit PNGs, VALIDITY_VALUE where the sparse depth is valid, else 0
GROUND_TRUTH = "ground_truth"  # 16-bit PNGs, metres * 256, 0 = invalid
ABSOLUTE_POSE = "absolute_pose"  # 4x4 camera-to-world text files
INTRINSICS = "intrinsics"  # the list kind whose entries name each frame's K file
INTRINSICS_FILE = "K.txt"  # <root>/data/<seq>/K.txt, 3x3 text

LIST_KINDS = (IMAGE, SPARSE_DEPTH, VALIDITY_MAP, GROUND_TRUTH, INTRINSICS)  # the lists a split has
VARIANT_KINDS = (SPARSE_DEPTH, VALIDITY_MAP)  # the kinds that come in sparse variants

VALIDITY_VALUE = 256  # VOID validity maps hold 0 or 256


def list_file_name(split: str, kind: str, variant: str | None = None) -> str:
    """The list file at the root: ("train", "image") -> "train_image.txt";
    ("test", "sparse_depth", "uniform_200") -> "test_sparse_depth_uniform_200.txt"."""
    return f"{split}_{kind}.txt" if variant is None else f"{split}_{kind}_{variant}.txt"


def variant_folder(kind: str, variant: str | None = None) -> str:
    """The folder inside data/<seq>/ of a kind's variant: None -> the plain folder (e.g. "sparse_depth")."""
    return kind if variant is None else f"{kind}_{variant}"
