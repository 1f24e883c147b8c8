"""Headless batch lip-sync, the same code path as the panel's button (bpy.ops.lipsync.generate).

Inside Blender:
  blender -b scene.blend --python-exit-code 1 --python blender_addon/cli.py -- \
      --object Face --audio voice.wav --template auto -o out.blend
With the bpy module (pip install bpy):
  python -m blender_addon.cli --blend scene.blend --object Face --audio voice.wav --template auto -o out.blend
Either form takes --strip NAME (an existing sound strip) instead of --audio, and --demo-face
(add the demo face first; no .blend needed):
  python -m blender_addon.cli --demo-face --audio examples/hello.wav -o hello.blend
Exit 0 on success; otherwise 1 with one line "visemenet-blender: error: ..." on stderr.
"""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if not __package__:             # run as a file (blender --python blender_addon/cli.py): the repo's core
    sys.path.insert(0, ROOT)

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
    p.add_argument("--template", default="auto", help="rig template name or 'auto'")
    p.add_argument("--strength", type=float, default=1.0)
    p.add_argument("--ja", type=float, default=1.0, help="jaw style gain")
    p.add_argument("--li", type=float, default=1.0, help="lip style gain")
    p.add_argument("--density", choices=tuple(DENSITIES), default=DEFAULT_DENSITY, help=density_help())
    p.add_argument("--offset", type=int, default=0, help="frame offset of the keys")
    p.add_argument("--drivers", action="store_true", help="key a controller and drive the shape keys")
    p.add_argument("--animation", default="", help="precomputed animation JSON instead of the engine")
    p.add_argument("-o", "--output", required=True, help="where to save the result .blend")
    return p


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
    import bpy
    if args.blend:
        if not os.path.isfile(args.blend):
            raise SystemExit(_fail(f"blend file not found: {args.blend}"))
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.blend))
    _addon()
    scene = bpy.context.scene
    if args.demo_face:
        bpy.ops.lipsync.demo_face()          # the registered add-on's demo face (it sets the target)
        args.object = args.object or scene.lipsync.target.name
    if not args.object:
        return _fail("--object is required (or --demo-face)")
    ob = bpy.data.objects.get(args.object)
    if ob is None:
        return _fail(f"no object named '{args.object}' in the file "
                     f"(objects: {', '.join(o.name for o in bpy.data.objects)[:200]})")
    s = scene.lipsync
    s.target = ob
    if args.audio:
        if not os.path.isfile(args.audio):
            return _fail(f"audio file not found: {args.audio}")
        s.source, s.filepath, s.file_frame = "FILE", os.path.abspath(args.audio), args.frame
    else:
        s.source, s.strip_name = "STRIP", args.strip
    tmpl = "AUTO" if args.template.lower() == "auto" else args.template
    try:
        s.template = tmpl
    except TypeError:
        return _fail(f"unknown rig template '{args.template}'")
    s.strength, s.ja_gain, s.li_gain = args.strength, args.ja, args.li
    s.density, s.frame_offset, s.use_drivers = args.density, args.offset, args.drivers
    s.animation_path = os.path.abspath(args.animation) if args.animation else ""
    try:
        bpy.ops.lipsync.generate()
    except RuntimeError as ex:
        msg = str(ex).strip().splitlines()[0] if str(ex).strip() else "lip-sync failed"
        return _fail(msg[len("Error: "):] if msg.startswith("Error: ") else msg)
    last = bpy.context.window_manager.lipsync_state      # what the operator's write() returned
    report = f"{last.last_keys} keys on {last.last_curves} curves ({last.last_template})"
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.output))
    print(f"visemenet-blender: {report} -> {args.output}")
    return 0


def _fail(msg) -> int:
    print(f"visemenet-blender: error: {msg}", file=sys.stderr)
    return 1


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
