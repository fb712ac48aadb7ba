"""Check a shot: OpenUSD's validators (pxr.UsdValidation) and fauna_usd's rules.

  fauna-usd validate shots/sh010
  fauna-usd validate shots/sh010 --quiet      # errors only

Prints one line per finding ([rule] prim.attribute frame F: what is wrong);
exits 1 when any is an error. The same rules, but OpenUSD's, gate `track`:
it refuses a shot they find errors in (fauna_usd.stage.validate.RULE_DOCS
lists them).
"""

from __future__ import annotations

from ._common import add_shot, parser


def main(argv=None) -> int:
    from ..stage.shot import Shot
    from ..stage.validate import validate_stage

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument("--quiet", action="store_true", help="print errors only")
    a = p.parse_args(argv)
    shot = Shot.open(a.shot)
    findings = validate_stage(shot.stage)
    errors = [f for f in findings if f.severity == "error"]
    for f in findings:
        if f.severity == "error" or not a.quiet:
            print(f)
    print(f"{shot.root_path}: {len(errors)} errors, {len(findings) - len(errors)} warnings")
    return 1 if errors else 0
