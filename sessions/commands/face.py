"""``touch-emotion face``: render an iCub LED face (or a contact sheet of every expression) to PNG."""

from __future__ import annotations

import argparse

from face_renderer import expressions as ex
from perception.errors import ConfigError

from ._deprecation import add_renamed

NAME = "face"
HELP = "render the iCub LED face of an emotion, expression, raw code or touch to a PNG file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # Values are checked in run() so that a bad one gives a single-line ConfigError.
    parser.add_argument("--emotion", help="emotion name, e.g. disgust, happiness, neutral")
    parser.add_argument("--expression", help="expression name from the table, e.g. hap, dis")
    parser.add_argument("--code", help="raw LED codes, e.g. leb=04,reb=01,mou=38,eli=38 or L04,R01,M38,S38")
    parser.add_argument("--touch", help="a touch class (hard, soft, caress, pinch): the face it maps to")
    add_renamed(
        parser,
        "--emotion-mapping",
        "--mapping",
        "mapping",
        default=None,
        help="touch -> emotion mapping for --touch: a JSON file or "
        "hard=happiness,soft=shyness,caress=disgust,pinch=anger (default the paper's)",
    )
    parser.add_argument("--all", action="store_true", help="a labelled contact sheet of every expression")
    parser.add_argument("--size", default="256", help="face size in px (64..4096, default 256)")
    parser.add_argument("--columns", default="3", help="faces per row of the contact sheet (default 3)")
    add_renamed(
        parser,
        "--out",
        "-o/--output",
        "output",
        default=None,
        metavar="FILE",
        help="PNG file to write (default face.png / face_contact_sheet.png)",
    )


def _int(text: str, what: str) -> int:
    try:
        return int(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be an integer, got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    from face_renderer.controller import EmotionController, face_commands, raw_commands
    from face_renderer.render import check_size, contact_sheet, encode_png, render_png

    chosen = [o for o in ("emotion", "expression", "code", "touch") if getattr(args, o)]
    if args.all and chosen:
        raise ConfigError(f"--all draws every expression; do not combine it with --{chosen[0]}")
    if len(chosen) > 1:
        raise ConfigError(f"give only one of --emotion, --expression, --code, --touch (got {', '.join(chosen)})")
    if not args.all and not chosen:
        raise ConfigError("say which face: --emotion NAME, --expression NAME, --code CODES, --touch CLASS or --all")
    if args.mapping and not args.touch:
        raise ConfigError("--emotion-mapping applies to --touch; give --touch CLASS too")
    size = check_size(_int(args.size, "--size"))

    if args.all:
        columns = _int(args.columns, "--columns")
        if columns < 1:
            raise ConfigError(f"--columns must be at least 1, got {columns}")
        png = encode_png(contact_sheet(size=size, columns=columns))
        out = args.output or "face_contact_sheet.png"
        _write(out, png)
        print(f"wrote {out}: contact sheet of {len(ex.EXPRESSIONS)} expressions, {size} px each")
        return 0

    if args.touch:
        ctrl = EmotionController(mapping=args.mapping, size=size)
        expr = ex.for_emotion(ctrl.emotion_for(args.touch))
        code = expr.code
    elif args.emotion:
        expr = ex.for_emotion(args.emotion)
        code = expr.code
    elif args.expression:
        name = args.expression.strip().lower()
        if name not in ex.EXPRESSIONS:
            raise ConfigError(f"unknown expression {args.expression!r}; known: {', '.join(ex.EXPRESSIONS)}")
        expr = ex.EXPRESSIONS[name]
        code = expr.code
    else:
        code = ex.parse_code(args.code)
        expr = ex.find_expression(code)
    out = args.output or "face.png"
    _write(out, render_png(code, size))
    label = f"{expr.name} ({expr.emotion})" if expr else "custom code"
    commands = face_commands(expr) if expr else raw_commands(code)
    print(f"wrote {out}: {label} {code}, {size}x{size} px")
    print("robot commands (/icub/face/emotions/in): " + "; ".join(commands))
    return 0


def _write(path: str, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
