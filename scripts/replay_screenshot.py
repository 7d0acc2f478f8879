"""A screenshot of a replay in headless Chromium (docs/figures/replay.png is the main job's
pilot-site replay with opt at frame 40, t = 8 s):

    .venv/bin/python scripts/replay_screenshot.py results/pilot-site-opt/replay.html \
        docs/figures/replay.png 40
"""

import sys

from cimkit.plotting.replay import browse_replay


def main() -> None:
    page, out = sys.argv[1], sys.argv[2]
    frame = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    seen = browse_replay(page, out, frame)
    problems = seen["problems"] or "none"
    print(f"wrote {out}: frame {seen['slider']} of {seen['frames']}, console problems: {problems}")
    if seen["problems"]:
        sys.exit(1)


if __name__ == "__main__":
    main()
