"""``coid export-onnx METHOD OUT.onnx``: the parser only (torch and onnx load when it runs)."""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("export-onnx", help="a method's network (dmgm, dmgm-nognss) or coid's "
                       "scorer MLP as ONNX, dynamic object counts; decisions stay numpy")
    p.add_argument("method", help="dmgm, dmgm-nognss, coid or coid-nognss (the baselines are "
                   "refused, with the reason)")
    p.add_argument("out", help="the .onnx file to write")
    p.add_argument("--checkpoint", help="weights to export (default: the shipped ones)")
    p.set_defaults(func=run)


def run(args) -> int:
    from coid.matchers.onnx_export import export_method

    path = export_method(args.method, args.out, args.checkpoint)
    print(f"wrote {path}")
    return 0
