"""docs/figures/inspect_page.png: the inspection page (laqbl_rl.inspect) in headless Chromium, the second query
pending after the operator answered "normal" to the first, the view zoomed on the gauge.

    .venv/bin/python scripts/inspect_screenshot.py [--out docs/figures/inspect_page.png]

The episode is the demo's (laqbl_rl.inspect.demo: a fixed task, a scripted policy that visits the gauge), not a
trained checkpoint's, so that the picture shows two queries. Needs Debian's chromium and chromium-driver
(scripts/install_chromium.sh) and the [inspect] extra.
"""

import argparse

import torch
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

from laqbl_rl.inspect.build import make_inspection_env
from laqbl_rl.inspect.demo import GaugeVisits, demo_sampler
from laqbl_rl.inspect.server import ThreadedServer, create_app
from laqbl_rl.inspect.session import InspectionSession

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--window-size=1240,1000")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="docs/figures/inspect_page.png")
    p.add_argument("--profile", default="/tmp/laqbl-inspect-chromium", help="a fresh --user-data-dir")
    args = p.parse_args()
    torch.set_num_threads(1)
    env = make_inspection_env("ours", 3, task_sampler=demo_sampler(), max_steps=40)
    session = InspectionSession(env, GaugeVisits(2), answer_timeout=300.0)
    with ThreadedServer(create_app(session)) as server:
        opts = webdriver.ChromeOptions()
        opts.binary_location = "/usr/bin/chromium"
        for flag in (*FLAGS, f"--user-data-dir={args.profile}"):
            opts.add_argument(flag)
        driver = webdriver.Chrome(options=opts, service=Service("/usr/bin/chromedriver"))
        try:
            wait = WebDriverWait(driver, 120)
            driver.get(server.url)

            def pending(qid):
                return lambda d: session.state()["pending"] and session.state()["pending"]["query_id"] == qid and \
                    d.find_element(By.CSS_SELECTOR, "button.answer").is_enabled()

            wait.until(pending(1))
            driver.find_element(By.CSS_SELECTOR, "button.answer[data-option='normal']").click()
            wait.until(pending(2))
            driver.find_element(By.ID, "viewport").send_keys("++", "ss")  # zoom 1.56x, shift down to the dial
            wait.until(lambda d: "Query 2" in d.find_element(By.ID, "status").text)
            driver.save_screenshot(args.out)
        finally:
            driver.quit()
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
