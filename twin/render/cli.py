"""``twin render RUN.mcap --out FILE [--camera NAME] [--plot KIND] [--fps F] [--width W]...``.

Wiring (twin/cli.py): ``add_parser(sub)`` on the ``twin`` sub-parsers, and
``return run(args)`` when ``args.command == "render"``.  Also runnable alone:
``python -m twin.render.cli RUN.mcap --out FILE``.  Values are parsed here, not by
argparse, so bad input gives one line naming the argument and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``render`` command to ``twin``'s sub-parsers."""
    p = subparsers.add_parser(
        "render", help="render a logged run offscreen to .mp4, .gif or .png key frames",
        description="Replay a run log (no re-simulation) in the scene and render it "
                    "offscreen; the format follows the extension of --out.")
    _arguments(p)
    return p


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_log", metavar="RUN", help="the run's .mcap log")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="output: .mp4 (libx264) or .gif, each with NAME.thumb.png beside it, "
                        "or .png (a sheet of key frames)")
    p.add_argument("--camera", default="split",
                   help="split (default: master and slave close-ups side by side) or one "
                        "scene camera as defined: overview, master_closeup, slave_closeup")
    p.add_argument("--plot", default="auto",
                   help="strip under the video: auto (default: force with force feedback, "
                        "else position error), error, force, none")
    p.add_argument("--fps", default="15", help="frames per simulated second (default 15)")
    p.add_argument("--width", default="640", help="frame width in pixels (default 640)")
    p.add_argument("--height", default="480", help="frame height in pixels (default 480)")
    p.add_argument("--keyframes", default="6", help=".png: number of key frames (default 6)")
    p.add_argument("--no-shadows", action="store_true",
                   help="no shadow mapping (about 4x faster on CPU rendering)")
    p.add_argument("--quiet", action="store_true", help="no progress line")


def _number(name, text, cast):
    from . import RenderError

    try:
        return cast(text)
    except ValueError:
        kind = "an integer" if cast is int else "a number"
        raise RenderError(name, f"must be {kind}, got {text!r}") from None


@contextlib.contextmanager
def _notices():
    """A truncated log's warning becomes one line ``twin render: ...: truncated``, printed
    as it is raised (before the frames); other warnings are shown as usual."""
    from twin.log.reader import LogTruncatedWarning

    with warnings.catch_warnings():
        warnings.simplefilter("always", LogTruncatedWarning)
        show = warnings.showwarning

        def showwarning(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, LogTruncatedWarning):
                print(f"twin render: {message}", file=sys.stderr, flush=True)
            else:
                show(message, category, filename, lineno, file, line)

        warnings.showwarning = showwarning
        yield


def _unreadable(cause) -> bool:
    """A log that cannot be read (damaged, cut before its first block): exit code 1; a log
    of another format stays bad input (2)."""
    from twin.log.reader import LogError

    return isinstance(cause, LogError) and cause.exit_code == 1


def run(args) -> int:
    """Run ``twin render`` for parsed ``args``; returns the exit code (2: bad input, 1: a log
    that cannot be read).  A truncated log is rendered up to where it ends, with one line on
    stderr saying so (``log ends at t = 0.09 s of 30 s: truncated``)."""
    from . import RenderError, render_run

    def progress(done, total):
        if done == total or done % 10 == 0:
            print(f"\rrender: frame {done}/{total}", end="\n" if done == total else "",
                  file=sys.stderr, flush=True)

    try:
        fps = _number("--fps", args.fps, float)
        width = _number("--width", args.width, int)
        height = _number("--height", args.height, int)
        keyframes = _number("--keyframes", args.keyframes, int)
        with _notices():
            info = render_run(args.run_log, args.out, camera=args.camera, fps=fps,
                              width=width, height=height, keyframes=keyframes,
                              shadows=not args.no_shadows, plot=args.plot,
                              progress=None if args.quiet else progress)
    except RenderError as exc:
        print(f"twin render: {exc}", file=sys.stderr)
        return 1 if _unreadable(exc.__cause__) else 2
    except OSError as exc:
        print(f"twin render: --out: cannot write {args.out!r} ({exc})", file=sys.stderr)
        return 2
    print(f"render: {info['frames']} frames ({info['width']}x{info['height']}, "
          f"{info['camera']}) of {info['simulated_s']:.2f} s simulated in "
          f"{info['wall_time_s']:.1f} s ({info['render_fps']:.1f} frames/s; setup "
          f"{info['setup_s']:.1f} s) -> {info['out']}"
          + (f" (thumbnail {info['thumbnail']})" if info["thumbnail"] else ""))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="twin render", description=__doc__.splitlines()[0])
    _arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
