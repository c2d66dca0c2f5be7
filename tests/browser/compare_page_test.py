"""report.html of `woc report A B` in headless Chromium: A is a small `woc demo` run, B a
`woc eval` of its model on the same cache. Every figure on the page equals the one in
comparison.json (data-json, data-key, data-unit; html_page.h), every image loads, and the
McNemar columns are filled for the test split both runs classified.

    compare_page_test.py --woc BUILD/apps/woc/woc --out FOLDER [--screens DIR]

FOLDER is emptied first and keeps the runs and the screenshot afterwards.
"""

import argparse
import os
import shutil
import subprocess

import report_page_test
import webdriver


def run(command):
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        webdriver.fail("%s exited with %d: %s" % (" ".join(command), result.returncode,
                                                   result.stderr[-2000:]))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--woc", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--screens", default=os.environ.get("WOC_SCREENS_DIR", ""))
    args = parser.parse_args()
    webdriver.find_browser()  # Skips before the runs when there is no browser.
    reports = report_page_test.make_run(args.woc, args.out)
    demo = os.path.dirname(reports)
    evaluation = os.path.join(args.out, "eval")
    run([args.woc, "eval", os.path.join(demo, "work/models/hog-hog"),
         os.path.join(demo, "work/features/hog-default.h5"), "--out", evaluation, "-q"])
    compared = os.path.join(args.out, "compare")
    run([args.woc, "report", reports, evaluation, "--out", compared, "-q"])
    with webdriver.Browser(1280, 900) as browser:
        browser.open_file(os.path.join(compared, "report.html"))
        print("%d images loaded" % browser.wait_for_images())
        documents = report_page_test.check_figures(browser, compared, at_least=20)
        split = documents["comparison.json"]["splits"][0]
        if split["overall"]["mcnemar"] is None:
            webdriver.fail("no McNemar test for split '%s': %s" % (split["split"],
                                                                  split["mcnemar_note"]))
        shot = browser.screenshot(os.path.join(args.out, "compare.png"))
    if args.screens:
        os.makedirs(args.screens, exist_ok=True)
        shutil.copy(shot, args.screens)
    print("PASSED")


if __name__ == "__main__":
    main()
