"""Headless batch lip-sync, the same code path as the panel's button (bpy.ops.lipsync.generate).

Inside Blender:
  blender -b scene.blend --python-exit-code 1 --python blender_addon/cli.py -- \
      --object Face --audio voice.wav --template auto -o out.blend
With the bpy module (pip install bpy):
  python -m blender_addon.cli --blend scene.blend --object Face --audio voice.wav --template auto -o out.blend
Either form takes --strip NAME (an existing sound strip) instead of --audio, --template auto |
NAME | PATH.json (a template file, e.g. one saved from the panel's mapping table), and
--demo-face (add the demo face first; no .blend needed):
  python -m blender_addon.cli --demo-face --audio examples/hello.wav -o hello.blend
Exit 0 on success; a problem the user can fix (a file that is not a .blend, a missing object,
-o into a missing folder or onto a folder, ...) exits 2 with one line "visemenet-blender: error:
..." on stderr, naming the file; anything else exits 1 with one line and a hint to rerun with
--debug (which prints the traceback). Warnings (the frame range extended, user templates
skipped, edits kept in a new take) go to stderr as "visemenet-blender: warning: ...".
In the `blender -b scene.blend` form Blender opens the scene itself, and an unreadable file ends
there with Blender's own one-line error and exit 1; `--blend` (both forms) is checked here.
The .blend is written by Blender's own save, which writes a temporary file beside the output and
renames it over, so a failed save never leaves a half-written output.
"""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if not __package__:             # run as a file (blender --python blender_addon/cli.py): the repo's core
    sys.path.insert(0, ROOT)

from visemenet_core import rigmap  # noqa: E402
from visemenet_core.keys.reduce import DEFAULT_DENSITY, DENSITIES, density_help  # noqa: E402


def build_parser():
    p = argparse.ArgumentParser(prog="visemenet-blender", description="Generate lip-sync keys in a .blend file")
    p.add_argument("--blend", help="the .blend to open (bpy module form; blender -b opens it itself)")
    p.add_argument("--object", help="the face mesh (default with --demo-face: Face)")
    p.add_argument("--demo-face", action="store_true",
                   help="first add the demo face (JALI shape keys + controller) to the scene")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--audio", help="a dialogue recording, added as a sound strip at --frame")
    src.add_argument("--strip", help="an existing sound strip")
    p.add_argument("--frame", type=int, default=1, help="start frame of the strip added for --audio")
    p.add_argument("--template", default="auto",
                   help="rig template name, 'auto', or a template file PATH.json (e.g. one saved "
                        "from the panel's mapping table)")
    p.add_argument("--strength", type=float, default=1.0)
    p.add_argument("--ja", type=float, default=1.0, help="jaw style gain")
    p.add_argument("--li", type=float, default=1.0, help="lip style gain")
    p.add_argument("--density", choices=tuple(DENSITIES), default=DEFAULT_DENSITY, help=density_help())
    p.add_argument("--offset", type=int, default=0, help="frame offset of the keys")
    p.add_argument("--drivers", action="store_true", help="key a controller and drive the shape keys")
    p.add_argument("--animation", default="", help="precomputed animation JSON instead of the engine")
    p.add_argument("--channel", choices=("mix", "left", "right"), default="mix",
                   help="which channel of a stereo sound carries the dialogue (default: the mix, "
                        "one channel instead when the mix cancels out)")
    p.add_argument("--no-extend-range", action="store_true",
                   help="leave the scene's frame range alone (default: extend its end to the last key)")
    p.add_argument("-o", "--output", required=True, help="where to save the result .blend")
    p.add_argument("--debug", action="store_true", help="print the traceback of an unexpected error")
    return p


BLEND_MAGIC = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")   # plain, gzip, zstd .blend


class UserError(Exception):
    """A problem on the command line or in its files: one line, exit 2."""


def _check_blend(path: str) -> str:
    if not os.path.exists(path):
        raise UserError(f"{path}: blend file not found")
    if not os.path.isfile(path):
        raise UserError(f"{path}: not a file")
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as ex:
        raise UserError(f"{path}: cannot read ({ex.strerror or ex})") from None
    if not head.startswith(BLEND_MAGIC):
        raise UserError(f"{path}: not a Blender file")
    return os.path.abspath(path)


def _check_output(path: str) -> str:
    """-o must name a file in an existing, writable folder (checked before any work)."""
    out = os.path.abspath(path)
    if os.path.isdir(out):
        raise UserError(f"{path}: is a folder; give the .blend file to write")
    folder = os.path.dirname(out)
    if not os.path.isdir(folder):
        raise UserError(f"{path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise UserError(f"{path}: the folder {folder} is not writable")
    return out


def _addon():
    """Register the repo's add-on unless an installed one already is (its operator then runs)."""
    import bpy
    if not hasattr(bpy.types.Scene, "lipsync"):
        if ROOT not in sys.path:
            sys.path.insert(0, ROOT)
        import blender_addon
        blender_addon.register()


def run(argv) -> int:
    args = build_parser().parse_args(argv)
    try:
        return _run(args)
    except UserError as ex:
        return _fail(str(ex), 2)
    except Exception as ex:            # a bug: one line, the traceback only with --debug
        if args.debug:
            import traceback
            traceback.print_exc()
        return _fail(f"{type(ex).__name__}: {ex} (rerun with --debug for the traceback)", 1)


def _run(args) -> int:
    import bpy
    out = _check_output(args.output)
    if args.audio and not os.path.isfile(args.audio):
        raise UserError(f"{args.audio}: audio file not found")
    if args.blend:
        path = _check_blend(args.blend)
        try:
            bpy.ops.wm.open_mainfile(filepath=path)
        except RuntimeError as ex:
            raise UserError(f"{args.blend}: cannot open ({_first_line(ex)})") from None
    _addon()
    from_addon = _addon_module("rigs")
    for problem in from_addon.template_problems():
        _warn(f"rig template skipped: {problem}")
    scene = bpy.context.scene
    if args.demo_face:
        bpy.ops.lipsync.demo_face()          # the registered add-on's demo face (it sets the target)
        args.object = args.object or scene.lipsync.target.name
    if not args.object:
        raise UserError("--object is required (or --demo-face)")
    ob = bpy.data.objects.get(args.object)
    if ob is None:
        raise UserError(f"no object named '{args.object}' in the file "
                        f"(objects: {', '.join(o.name for o in bpy.data.objects)[:200]})")
    s = scene.lipsync
    s.target = ob
    if args.audio:
        s.source, s.filepath, s.file_frame = "FILE", os.path.abspath(args.audio), args.frame
    else:
        s.source, s.strip_name = "STRIP", args.strip
    if rigmap.is_template_path(args.template):
        path = os.path.abspath(args.template)
        if not os.path.isfile(path):
            raise UserError(f"{args.template}: template file not found")
        try:
            _addon_module("rigs").template_from_file(path)        # one line when it is not one
        except Exception as ex:
            raise UserError(_first_line(ex)) from None
        s.template, s.template_file = "AUTO", path
    else:
        tmpl = "AUTO" if args.template.lower() == "auto" else args.template
        try:
            s.template_file = ""
            s.template = tmpl
        except TypeError:
            raise UserError(f"unknown rig template '{args.template}'") from None
    s.strength, s.ja_gain, s.li_gain = args.strength, args.ja, args.li
    s.density, s.frame_offset, s.use_drivers = args.density, args.offset, args.drivers
    s.extend_range = not args.no_extend_range
    s.channel = args.channel.upper()
    s.animation_path = os.path.abspath(args.animation) if args.animation else ""
    try:
        bpy.ops.lipsync.generate()
    except RuntimeError as ex:
        msg = _first_line(ex) or "lip-sync failed"
        raise UserError(msg[len("Error: "):] if msg.startswith("Error: ") else msg) from None
    last = bpy.context.window_manager.lipsync_state      # what the operator's write() returned
    for w in filter(None, last.last_warnings.split("\n")):
        _warn(w)
    report = f"{last.last_keys} keys on {last.last_curves} curves ({last.last_template})"
    try:
        bpy.ops.wm.save_as_mainfile(filepath=out)
    except RuntimeError as ex:
        raise UserError(f"{args.output}: cannot save ({_first_line(ex)})") from None
    print(f"visemenet-blender: {report}, frames {scene.frame_start}-{scene.frame_end} -> {args.output}")
    return 0


def _first_line(ex) -> str:
    text = str(ex).strip()
    return text.splitlines()[0] if text else type(ex).__name__


def _addon_module(name):
    """A module of the add-on whose operator runs (installed extension/legacy, or the repo's)."""
    import bpy
    root = bpy.types.LIPSYNC_OT_generate.__module__.rsplit(".", 1)[0]
    return sys.modules[f"{root}.{name}"]


def _warn(msg) -> None:
    print(f"visemenet-blender: warning: {msg}", file=sys.stderr)


def _fail(msg, code=2) -> int:
    print(f"visemenet-blender: error: {msg}", file=sys.stderr)
    return code


def main():
    import bpy
    in_blender = bool(bpy.app.binary_path)
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else ([] if in_blender else sys.argv[1:])
    try:
        rc = run(argv)
    except SystemExit as ex:          # argparse errors and usage
        rc = ex.code if isinstance(ex.code, int) else 1
    sys.stdout.flush()
    sys.stderr.flush()
    if in_blender:
        sys.exit(rc)
    os._exit(rc)                      # the bpy module must not run its exit handlers (blender.md)


if __name__ == "__main__":
    main()
