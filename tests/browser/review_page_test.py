"""The review sheets of `woc dataset review` in headless Chromium, on a dataset this test writes
(source photos, crops cut from them, an index.jsonl naming each crop's box and source): every
image loads, ticking a reject box puts the image's line in the list, a reload keeps the ticks,
the keys move the focus and reject, and the crop's box lies where the index puts it.

    review_page_test.py --woc BUILD/apps/woc/woc --out FOLDER [--screens DIR]

FOLDER is emptied first and keeps the dataset, the pages and the screenshots afterwards.
"""

import argparse
import hashlib
import json
import os
import shutil
import struct
import subprocess
import zlib

import webdriver


def png_bytes(pixels):
    """An 8-bit RGB PNG of `pixels` (rows of (r, g, b) tuples)."""
    raw = b"".join(b"\x00" + bytes(c for pixel in row for c in pixel) for row in pixels)

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", len(pixels[0]), len(pixels), 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw))
            + chunk(b"IEND", b""))


def source_photo(seed, width=320, height=240):
    """A grey floor with a coloured block; different seeds give different blocks."""
    colour = ((seed * 70) % 256, (seed * 130) % 256, (seed * 40 + 90) % 256)
    return [[colour if 60 + seed * 10 <= x < 200 + seed * 10 and 40 <= y < 200
             else ((x + y + seed * 3) % 64 + 96,) * 3 for x in range(width)] for y in range(height)]


def write_dataset(root):
    """Two source photos of class human, two crops each; returns the records by id."""
    records = []
    for photo in range(2):
        pixels = source_photo(photo)
        source = png_bytes(pixels)
        source_path = os.path.join(root, "..", "sources", "photo%d.png" % photo)
        os.makedirs(os.path.dirname(source_path), exist_ok=True)
        with open(source_path, "wb") as f:
            f.write(source)
        for k, (x0, y0, x1, y1) in enumerate([(50, 30, 150, 210), (150, 60, 300, 220)]):
            crop = [row[x0:x1] for row in pixels[y0:y1]]
            data = png_bytes(crop)
            crop_id = "photo%d~%d" % (photo, k)
            relative = "images/human/%s.png" % crop_id
            os.makedirs(os.path.join(root, "images/human"), exist_ok=True)
            with open(os.path.join(root, relative), "wb") as f:
                f.write(data)
            records.append({"id": crop_id, "class": "human", "split": "train", "path": relative,
                            "sha256": hashlib.sha256(data).hexdigest(), "source": "folder",
                            "width": x1 - x0, "height": y1 - y0, "crop": [x0, y0, x1, y1],
                            "box": [x0 + 5, y0 + 5, x1 - 5, y1 - 5],
                            "source_sha256": hashlib.sha256(source).hexdigest(),
                            "origin": {"path": os.path.abspath(source_path)}})
    with open(os.path.join(root, "index.jsonl"), "w") as f:
        f.writelines(json.dumps(record) + "\n" for record in records)
    return {record["id"]: record for record in records}


def make_pages(woc, out):
    shutil.rmtree(out, ignore_errors=True)
    dataset = os.path.join(out, "data", "set")
    os.makedirs(dataset)
    records = write_dataset(dataset)
    pages = os.path.join(out, "review")
    command = [woc, "dataset", "review", dataset, "--out", pages, "-q"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        webdriver.fail("%s exited with %d: %s" % (" ".join(command), result.returncode,
                                                   result.stderr[-2000:]))
    return os.path.join(pages, "human.html"), records


def expect(condition, message):
    if not condition:
        webdriver.fail(message)


def state(browser):
    return browser.run("""
        return {lines: document.getElementById('lines').value,
                ticked: Array.from(document.querySelectorAll('figure.item'))
                    .filter(f => f.querySelector('input.reject').checked).map(f => f.dataset.line),
                focus: Array.from(document.querySelectorAll('figure.item'))
                    .indexOf(document.activeElement)};""")


def check_ticks(browser, ids):
    second = browser.find_all("figure.item input.reject")[1]
    browser.click(second)
    want = ids[1] + "  # reason"
    now = state(browser)
    expect(now["lines"] == want, "after ticking %s the list reads %r" % (ids[1], now["lines"]))
    browser.refresh()
    browser.wait_for("return document.getElementById('lines') !== null;", what="the reload")
    now = state(browser)
    expect(now["ticked"] == [want] and now["lines"] == want,
           "after a reload the ticks are %r and the list %r" % (now["ticked"], now["lines"]))
    print("tick and reload: the list keeps %r" % want)


def check_keys(browser, ids):
    browser.send_keys("jj")
    expect(state(browser)["focus"] == 1, "j j should focus the second image")
    browser.send_keys("k")
    expect(state(browser)["focus"] == 0, "k should focus the first image")
    browser.send_keys("x")
    now = state(browser)
    want = [ids[0] + "  # reason", ids[1] + "  # reason"]
    expect(now["ticked"] == want and now["lines"] == "\n".join(want),
           "x on the first image should tick it: ticked %r, list %r" % (now["ticked"],
                                                                          now["lines"]))
    print("keys: j j k x moved the focus and rejected %s" % ids[0])


def check_source_box(browser, records, ids):
    first = browser.find("figure.item button.where")
    browser.click(first)
    box = browser.run("""
        const f = document.querySelector('figure.item');
        const s = f.querySelector('.source'), b = s.querySelector('.box.crop');
        const si = s.querySelector('img').getBoundingClientRect(), bi = b.getBoundingClientRect();
        return {shown: getComputedStyle(s).display !== 'none',
                left: (bi.left - si.left) / si.width, width: bi.width / si.width};""")
    crop = records[ids[0]]["crop"]
    expect(box["shown"], "the source copy should show after 'in source' is clicked")
    expect(abs(box["left"] - crop[0] / 320) < 0.02 and abs(box["width"] - (crop[2] - crop[0]) / 320)
           < 0.02, "the crop box of %s is at %r, the index says %r of 320 px" % (ids[0], box, crop))
    print("source: the crop box of %s sits at %.3f, width %.3f of the photo" %
          (ids[0], box["left"], box["width"]))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--woc", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--screens", default=os.environ.get("WOC_SCREENS_DIR", ""))
    args = parser.parse_args()
    webdriver.find_browser()
    page, records = make_pages(args.woc, args.out)
    with webdriver.Browser(1280, 900) as browser:
        browser.open_file(page)
        # The profile is new; cleared anyway so that ticks left by another run cannot pass.
        browser.run("localStorage.clear();")
        browser.refresh()
        browser.load_lazy_images()
        print("%d images loaded" % browser.wait_for_images())
        ids = browser.run("return Array.from(document.querySelectorAll('figure.item summary'))"
                          ".map(s => s.textContent);")
        expect(ids == sorted(records), "the sheet lists %r, the index %r" % (ids, sorted(records)))
        check_ticks(browser, ids)
        check_keys(browser, ids)
        check_source_box(browser, records, ids)
        shot = browser.screenshot(os.path.join(args.out, "review.png"))
    if args.screens:
        os.makedirs(args.screens, exist_ok=True)
        shutil.copy(shot, args.screens)
    print("PASSED")


if __name__ == "__main__":
    main()
