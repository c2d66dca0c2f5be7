"""report.html of `woc reproduce` and of its `woc detect` run (through `woc demo` on a small
synthetic warehouse) in headless Chromium: every image loads, and every figure on each page
equals the one in the JSON file it names (data-json, data-key, data-unit; html_page.h).

    report_page_test.py --woc BUILD/apps/woc/woc --out FOLDER [--screens DIR]

FOLDER is emptied first and keeps the run and the screenshot afterwards.
"""

import argparse
import json
import os
import shutil
import subprocess

import webdriver


def json_value(document, pointer):
    value = document
    for part in pointer.strip("/").split("/"):
        value = value[int(part)] if isinstance(value, list) else value[part]
    return value


def expected_text(value, unit):
    if value is None:
        return "n/a"
    if unit == "percent":
        return "%.1f" % (value * 100)
    return "%.3f" % value if unit == "decimal" else str(value)


def make_run(woc, out):
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    demo = os.path.join(out, "demo")
    command = [woc, "demo", "--out", demo, "--model", "hog", "--train-frames", "30",
               "--test-frames", "12", "--validation-frames", "8", "-q"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        webdriver.fail("%s exited with %d: %s" % (" ".join(command), result.returncode,
                                                   result.stderr[-2000:]))
    return os.path.join(demo, "reports")


def check_figures(browser, reports, at_least=20, baseline=False):
    """Every [data-key] cell (with `baseline`, every [data-baseline-key] cell) against the JSON
    file its enclosing element names (data-json, data-baseline-json), relative to the page."""
    key, source = ("baselineKey", "baselineJson") if baseline else ("key", "json")
    cells = browser.run("""
        const key = arguments[0], source = arguments[1];
        const attribute = s => 'data-' + s.replace(/[A-Z]/g, c => '-' + c.toLowerCase());
        return Array.from(document.querySelectorAll('[' + attribute(key) + ']')).map(c => ({
          json: c.closest('[' + attribute(source) + ']').dataset[source], key: c.dataset[key],
          unit: c.dataset.unit, text: c.textContent}));""", key, source)
    if len(cells) < at_least:
        webdriver.fail("only %d figures with a data-key on the page" % len(cells))
    documents = {}
    for cell in cells:
        if cell["json"] not in documents:
            with open(os.path.join(reports, cell["json"])) as f:
                documents[cell["json"]] = json.load(f)
        expected = expected_text(json_value(documents[cell["json"]], cell["key"]), cell["unit"])
        if cell["text"] != expected:
            webdriver.fail("%s %s shows '%s', the JSON has '%s'" % (cell["json"], cell["key"],
                                                                  cell["text"], expected))
    print("%d figures equal their JSON values in %s" % (len(cells), ", ".join(sorted(documents))))
    return documents


def compare_runs(woc, demo, out):
    """`woc eval` of the demo's model on its test split, beside the validation split's report."""
    folder = os.path.join(out, "eval")
    command = [woc, "eval", os.path.join(demo, "work/models/hog-hog"),
               os.path.join(demo, "work/features/hog-default.h5"), "--images",
               os.path.join(demo, "dataset"), "--compare-with",
               os.path.join(demo, "reports/hog-hog/validation/evaluation.json"), "--out", folder]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        webdriver.fail("%s exited with %d: %s" % (" ".join(command), result.returncode,
                                                   result.stderr[-2000:]))
    return folder


def check_sections(browser, documents):
    sections = browser.run("return Array.from(document.querySelectorAll('section h2'))"
                           ".map(h => h.textContent);")
    if not any(title.startswith("Table 2") for title in sections):
        webdriver.fail("no Table 2 section on the page: %s" % sections)
    crops = browser.run("return document.querySelectorAll('.strip figure').length;")
    wrong = browser.run("return document.querySelectorAll('.strip figure.wrong').length;")
    expected_wrong = sum(min(12, m["support"] - m["correct"])
                         for d in documents.values() for m in d["result"]["per_class"])
    if wrong != expected_wrong:
        webdriver.fail("%d wrong crops shown, expected %d from the JSON" % (wrong, expected_wrong))
    print("sections %s; %d crops, %d of them wrong" % (sections, crops, wrong))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--woc", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--screens", default=os.environ.get("WOC_SCREENS_DIR", ""))
    args = parser.parse_args()
    webdriver.find_browser()  # Skips before the run when there is no browser.
    reports = make_run(args.woc, args.out)
    with webdriver.Browser(1280, 1000) as browser:
        browser.open_file(os.path.join(reports, "report.html"))
        images = browser.wait_for_images()
        print("%d images loaded" % images)
        documents = check_figures(browser, reports)
        check_sections(browser, documents)
        shot = browser.screenshot(os.path.join(args.out, "report.png"))
        browser.run("document.querySelector('h3:nth-of-type(2)').scrollIntoView();")
        lower = browser.screenshot(os.path.join(args.out, "report-crops.png"))
        detect = os.path.join(os.path.dirname(reports), "work", "detect")
        browser.open_file(os.path.join(detect, "report.html"))
        print("detect: %d images loaded" % browser.wait_for_images())
        check_figures(browser, detect, at_least=15)
        frames = browser.run("return document.querySelectorAll('.strip figure a').length;")
        annotated = len(os.listdir(os.path.join(detect, "annotated")))
        if frames != annotated:
            webdriver.fail("the detect page shows %d frames, annotated/ holds %d" % (frames,
                                                                                  annotated))
        detect_shot = browser.screenshot(os.path.join(args.out, "detect-report.png"))
        compared = compare_runs(args.woc, os.path.dirname(reports), args.out)
        browser.open_file(os.path.join(compared, "report.html"))
        print("eval --compare-with: %d images loaded" % browser.wait_for_images())
        check_figures(browser, compared)
        check_figures(browser, compared, at_least=5, baseline=True)
    if args.screens:
        os.makedirs(args.screens, exist_ok=True)
        for path in (shot, lower, detect_shot):
            shutil.copy(path, args.screens)
    print("PASSED")


if __name__ == "__main__":
    main()
