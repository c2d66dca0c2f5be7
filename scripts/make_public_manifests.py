#!/usr/bin/env python3
"""Writes manifests/{forklift,pallet,human}.jsonl from ../shared/realdata/crops.csv.

A maintainer's tool (standard library only); neither the build nor the tests run it. The
manifests it writes point at the original public photos the real crops were cut from, so that
anyone online can rebuild the same images with

    woc dataset fetch manifests/forklift.jsonl manifests/pallet.jsonl manifests/human.jsonl \\
        --out datasets/public

Usage: python3 scripts/make_public_manifests.py [--csv CROPS_CSV] [--out DIR]

What crops.csv holds, one row per crop: path,split,class,photo,width,height,box_in_photo,repo,
commit,original_path,licence. How this script reads it:

* `photo` is a key of the original photo (e.g. "fk:01FVZIGPUGWI"). All crops of one photo come
  from the same file (repo, commit, original_path) and share one split; the script checks both.
* `box_in_photo` is "x_min,y_min,x_max,y_max" with the max exclusive, NOT "x,y,w,h": for every
  row x_max - x_min == width and y_max - y_min == height (checked; where the box starts at 0,0
  both readings agree, elsewhere only this one fits). woc's manifest boxes use the same
  convention, so the corners are copied as they are.
* `width` and `height` are the size of the CROP, not of the photo: the CSV does not give the
  photos' sizes. The check that every box lies inside its photo therefore uses the sizes that
  are documented elsewhere (PHOTO_SIZE below) and is skipped for photos of unknown size.

One manifest record per photo and class: a photo with crops of two classes (a forklift photo
with people on it) gets one record in each class's file, with ids that differ by the class.
"""

import argparse
import collections
import csv
import json
import os
import re
import sys
import tempfile
import urllib.parse

CLASSES = ("forklift", "pallet", "human")

# The prefix of the `photo` key names the collection the photo belongs to. INRIA photos are the
# INRIA person dataset (woc source "inria"); the forklift and pallet photos are Roboflow exports
# published on GitHub, none of the paper's sources, so their source is "web".
SOURCE_OF_COLLECTION = {"fk": "web", "pal": "web", "inria": "inria"}

# Photo sizes (width, height) in pixels where they are documented, since the CSV gives only the
# crop sizes. fk: the Roboflow "forklift-dsitv" export is 416x416 (../shared/realdata/README.md).
# inria: INRIAPerson/96X160H96 holds 96x160 normalised person windows (the folder's name).
# pal: not documented anywhere here, so the pallet boxes are checked only for being non-empty.
PHOTO_SIZE = {"fk": (416, 416), "inria": (96, 160)}

ID_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")
MAX_ID_LENGTH = 128


class CsvError(Exception):
    pass


def parse_box(text, width, height, where):
    try:
        x_min, y_min, x_max, y_max = (int(v) for v in text.split(","))
    except ValueError:
        raise CsvError(f"{where}: box_in_photo: expected 4 integers, found {text!r}") from None
    if x_max - x_min != width or y_max - y_min != height:
        raise CsvError(f"{where}: box_in_photo {text!r} does not span the crop's "
                       f"{width}x{height} pixels as x_min,y_min,x_max,y_max")
    if x_min < 0 or y_min < 0 or x_min >= x_max or y_min >= y_max:
        raise CsvError(f"{where}: box_in_photo {text!r} is empty or negative")
    return [x_min, y_min, x_max, y_max]


def raw_url(repo, commit, path):
    return ("https://raw.githubusercontent.com/" + urllib.parse.quote(repo, safe="/") + "/" +
            urllib.parse.quote(commit, safe="") + "/" + urllib.parse.quote(path, safe="/"))


def record_id(photo, class_name):
    # "fk:01FVZIGPUGWI" -> "fk-01FVZIGPUGWI-forklift": the class suffix keeps the two records of
    # a photo with two classes apart.
    collection, _, name = photo.partition(":")
    return ID_UNSAFE.sub("_", f"{collection}-{name}-{class_name}")


def read_photos(csv_path):
    """Returns {(photo, class): record dict} and the crop count read."""
    photos = {}
    origin_of_photo = {}
    rows = 0
    with open(csv_path, newline="", encoding="utf-8") as handle:
        for line, row in enumerate(csv.DictReader(handle), start=2):
            rows += 1
            where = f"{csv_path}:{line}"
            class_name = row["class"]
            if class_name not in CLASSES:
                raise CsvError(f"{where}: class: expected one of {CLASSES}, found {class_name!r}")
            if row["split"] not in ("train", "test"):
                raise CsvError(f"{where}: split: expected train or test, found {row['split']!r}")
            photo = row["photo"]
            collection = photo.partition(":")[0]
            if collection not in SOURCE_OF_COLLECTION:
                raise CsvError(f"{where}: photo {photo!r}: unknown collection {collection!r}")
            box = parse_box(row["box_in_photo"], int(row["width"]), int(row["height"]), where)
            size = PHOTO_SIZE.get(collection)
            if size is not None and (box[2] > size[0] or box[3] > size[1]):
                raise CsvError(f"{where}: box {box} leaves the {size[0]}x{size[1]} photo")
            origin = (row["repo"], row["commit"], row["original_path"], row["split"],
                      row["licence"])
            if origin_of_photo.setdefault(photo, origin) != origin:
                raise CsvError(f"{where}: photo {photo!r}: file, split or licence differ from "
                               f"its earlier crops: {origin} vs {origin_of_photo[photo]}")
            record = photos.get((photo, class_name))
            if record is None:
                repo, commit, path, split, licence = origin
                record = {
                    "id": record_id(photo, class_name),
                    "class": class_name,
                    "source": SOURCE_OF_COLLECTION[collection],
                    "url": raw_url(repo, commit, path),
                    "boxes": [],
                    "split": split,
                    "license": licence,
                    "attribution": f"github.com/{repo} at commit {commit}: {path}",
                }
                photos[(photo, class_name)] = record
            if box in record["boxes"]:
                raise CsvError(f"{where}: photo {photo!r} lists box {box} twice for {class_name}")
            record["boxes"].append(box)
    return photos, rows


def check_ids(records):
    seen = set()
    for record in records:
        identifier = record["id"]
        if len(identifier) > MAX_ID_LENGTH or identifier.startswith("."):
            raise CsvError(f"id {identifier!r} is not a valid woc record id")
        if identifier in seen:
            raise CsvError(f"id {identifier!r} would be used twice")
        seen.add(identifier)


def counts_header(records):
    lines = []
    for split in ("train", "test"):
        chosen = [r for r in records if r["split"] == split]
        lines.append(f"# counts {split}: records={len(chosen)} "
                     f"boxes={sum(len(r['boxes']) for r in chosen)}")
    lines.append(f"# counts all: records={len(records)} "
                 f"boxes={sum(len(r['boxes']) for r in records)}")
    return lines


def write_atomically(path, text):
    folder = os.path.dirname(os.path.abspath(path))
    fd, temporary = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".jsonl")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--csv", default=os.path.join(root, "..", "shared", "realdata",
                                                      "crops.csv"),
                        help="crops.csv of the real crops (default: ../shared/realdata/)")
    parser.add_argument("--out", default=os.path.join(root, "manifests"),
                        help="folder for the three manifests (default: manifests/)")
    args = parser.parse_args()

    try:
        photos, rows = read_photos(args.csv)
        records = sorted(photos.values(), key=lambda r: r["id"])
        for record in records:
            record["boxes"].sort()
        check_ids(records)
    except (CsvError, KeyError, ValueError) as error:
        print(f"make_public_manifests: {error}", file=sys.stderr)
        return 1

    for class_name in CLASSES:
        chosen = [r for r in records if r["class"] == class_name]
        header = [
            "# Generated by scripts/make_public_manifests.py from ../shared/realdata/crops.csv;",
            "# do not edit by hand. One record per original photo; the URLs are the public",
            "# photos on raw.githubusercontent.com at a fixed commit. See manifests/README.md.",
            f"# class: {class_name}",
        ] + counts_header(chosen)
        body = [json.dumps(r, ensure_ascii=False) for r in chosen]
        path = os.path.join(args.out, f"{class_name}.jsonl")
        write_atomically(path, "\n".join(header + body) + "\n")
        sources = collections.Counter(r["source"] for r in chosen)
        counts = ", ".join(line[len("# counts "):] for line in counts_header(chosen))
        print(f"{os.path.relpath(path)}: {counts}; sources " +
              ", ".join(f"{s}={n}" for s, n in sorted(sources.items())))
    print(f"{rows} crops from {len({k[0] for k in photos})} photos -> {len(records)} records")
    return 0


if __name__ == "__main__":
    sys.exit(main())
