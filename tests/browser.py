"""How the tests and benchmarks launch Debian's chromium (Playwright's own browser cannot
be downloaded here; without the networking flags chromium keeps calling hosts it cannot
reach)."""

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--no-first-run", "--disable-sync"]  # fmt: skip
