"""Scrapes a skyhold metrics endpoint (HOST:PORT) after the compliance suite
ran against the server, parses the Prometheus text format and checks that
the counters saw that load: steps, RPCs, sessions and state store commits
counted, no failed commit, build info present. Run by scripts/test_container.sh."""

import re
import sys
import urllib.request

text = urllib.request.urlopen(f"http://{sys.argv[1]}/metrics", timeout=5).read().decode()


def total(name: str) -> float:
    """The sum of every sample of `name`, whatever its labels."""
    pattern = re.compile(rf"^{name}(?:\{{[^}}]*\}})? ([0-9.eE+-]+)$", re.M)
    return sum(float(v) for v in pattern.findall(text))


steps = total("skyhold_steps_total")
rpcs = total("skyhold_rpcs_handled_total")
created = total("skyhold_sessions_created_total")
commits = total("skyhold_state_commits_total")
assert steps > 0 and created > 0 and rpcs > created, (steps, rpcs, created)
# The image keeps its sessions in its volume: the state store commits.
assert commits > 0 and total("skyhold_state_commit_failures_total") == 0, commits
assert "skyhold_build_info" in text, "no build info"
print(
    f"test-container: the scrape counts {steps:.0f} steps, {rpcs:.0f} RPCs, "
    f"{created:.0f} sessions created, {commits:.0f} state commits"
)
