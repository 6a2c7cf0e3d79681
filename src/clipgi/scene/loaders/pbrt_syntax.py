"""pbrt scene-file syntax: tokens and directives (no scene semantics here).

Tokens: double-quoted strings (with \\" escapes), numbers, bare words (directive names, true/false),
'[' and ']'; '#' starts a comment to the end of the line. A directive is a bare word followed by its
positional arguments and then a parameter list of ``"type name" value`` pairs, where value is one token
or a bracketed list.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from .common import fail, warn

_TOKEN = re.compile(
    r"""
    (?P<ws>\s+) | (?P<comment>\#[^\n]*) |
    (?P<str>"(?:[^"\\\n]|\\.)*") |
    (?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![A-Za-z_])) |
    (?P<open>\[) | (?P<close>\]) |
    (?P<word>[A-Za-z_][A-Za-z0-9_]*)
""",
    re.VERBOSE,
)

PARAM_TYPES = (
    "integer",
    "float",
    "point2",
    "vector2",
    "point3",
    "vector3",
    "normal3",
    "normal",
    "point",
    "vector",
    "color",
    "rgb",
    "spectrum",
    "blackbody",
    "bool",
    "string",
    "texture",
)

# Positional arguments per directive: a string of 's' (string), 'n' (number), 'w' (bare word); a number
# group 'N16' means 16 numbers, optionally bracketed. True in the second slot = a parameter list follows.
DIRECTIVES: dict[str, tuple[str, bool]] = {
    "WorldBegin": ("", False),
    "WorldEnd": ("", False),
    "AttributeBegin": ("", False),
    "AttributeEnd": ("", False),
    "TransformBegin": ("", False),
    "TransformEnd": ("", False),
    "ObjectEnd": ("", False),
    "ReverseOrientation": ("", False),
    "Identity": ("", False),
    "Transform": ("N16", False),
    "ConcatTransform": ("N16", False),
    "Translate": ("N3", False),
    "Scale": ("N3", False),
    "Rotate": ("N4", False),
    "LookAt": ("N9", False),
    "TransformTimes": ("N2", False),
    "ActiveTransform": ("w", False),
    "CoordinateSystem": ("s", False),
    "CoordSysTransform": ("s", False),
    "Camera": ("s", True),
    "Film": ("s", True),
    "Sampler": ("s", True),
    "Integrator": ("s", True),
    "PixelFilter": ("s", True),
    "Accelerator": ("s", True),
    "ColorSpace": ("s", False),
    "Option": ("", True),
    "MakeNamedMedium": ("s", True),
    "MediumInterface": ("S", False),
    "Texture": ("sss", True),
    "Material": ("s", True),
    "MakeNamedMaterial": ("s", True),
    "NamedMaterial": ("s", False),
    "LightSource": ("s", True),
    "AreaLightSource": ("s", True),
    "Shape": ("s", True),
    "ObjectBegin": ("s", False),
    "ObjectInstance": ("s", False),
    "Attribute": ("s", True),
    "Include": ("s", False),
    "Import": ("s", False),
}


@dataclass
class Token:
    kind: str  # 'str', 'num', 'word', '[', ']'
    value: object
    line: int


@dataclass
class Param:
    type: str
    name: str
    values: list


@dataclass
class Directive:
    name: str
    args: list
    params: dict[str, Param] = field(default_factory=dict)
    line: int = 0
    file: str = ""


def tokenize(path, text: str) -> list[Token]:
    out: list[Token] = []
    pos, line, n = 0, 1, len(text)
    match = _TOKEN.match
    while pos < n:
        m = match(text, pos)
        if m is None:
            ch = text[pos]
            if ch == '"':
                raise fail(path, f"line {line}: unterminated string")
            raise fail(path, f"line {line}: unexpected character {ch!r}")
        kind = m.lastgroup
        s = m.group()
        if kind == "str":
            out.append(Token("str", re.sub(r"\\(.)", r"\1", s[1:-1]), line))
        elif kind == "num":
            out.append(Token("num", float(s), line))
        elif kind == "word":
            out.append(Token("word", s, line))
        elif kind == "open":
            out.append(Token("[", None, line))
        elif kind == "close":
            out.append(Token("]", None, line))
        line += s.count("\n")
        pos = m.end()
    return out


def _value(path, toks: list[Token], i: int) -> tuple[list, int]:
    """One parameter value: a single token or a bracketed list. Returns (values, next index)."""
    if i >= len(toks):
        raise fail(path, "file ends inside a parameter list")
    t = toks[i]
    if t.kind == "[":
        vals, i = [], i + 1
        while i < len(toks) and toks[i].kind != "]":
            if toks[i].kind == "[":
                raise fail(path, f"line {toks[i].line}: nested '['")
            vals.append(toks[i].value)
            i += 1
        if i >= len(toks):
            raise fail(path, f"line {t.line}: '[' is never closed")
        return vals, i + 1
    if t.kind in ("str", "num") or (t.kind == "word" and t.value in ("true", "false")):
        return [t.value], i + 1
    raise fail(path, f"line {t.line}: expected a parameter value, got {t.value!r}")


def _numbers(path, toks, i, count, name, line):
    if i < len(toks) and toks[i].kind == "[":
        vals, j = _value(path, toks, i)
    else:
        vals, j = [t.value for t in toks[i : i + count]], i + count
        if any(t.kind != "num" for t in toks[i : i + count]):
            raise fail(path, f"line {line}: {name} needs {count} numbers")
    if len(vals) != count or not all(isinstance(v, float) for v in vals):
        raise fail(path, f"line {line}: {name} needs {count} numbers, got {len(vals)}")
    return vals, j


def parse(path, text: str) -> list[Directive]:
    """Tokenize and group into directives. Unknown directives are skipped with a warning."""
    toks = tokenize(path, text)
    out: list[Directive] = []
    i = 0
    while i < len(toks):
        t = toks[i]
        if t.kind != "word":
            raise fail(
                path, f"line {t.line}: expected a directive, got {t.value if t.kind != '[' else '['!r}"
            )
        name = t.value
        i += 1
        if name not in DIRECTIVES:
            warn(path, f"line {t.line}: unknown directive {name!r} skipped")
            while i < len(toks) and not (toks[i].kind == "word" and toks[i].value not in ("true", "false")):
                i += 1
            continue
        spec, has_params = DIRECTIVES[name]
        args: list = []
        if spec.startswith("N"):
            args, i = _numbers(path, toks, i, int(spec[1:]), name, t.line)
        elif spec == "S":  # one or more strings
            while i < len(toks) and toks[i].kind == "str":
                args.append(toks[i].value)
                i += 1
        else:
            for kind in spec:
                want = "str" if kind == "s" else "word"
                if i >= len(toks) or toks[i].kind != want:
                    raise fail(path, f"line {t.line}: {name} expects a {'string' if kind == 's' else 'word'}")
                args.append(toks[i].value)
                i += 1
        d = Directive(name, args, {}, t.line, str(path))
        if has_params:
            while i < len(toks) and toks[i].kind == "str":
                decl = toks[i].value.split()
                if len(decl) != 2:
                    raise fail(
                        path,
                        f"line {toks[i].line}: bad parameter declaration {toks[i].value!r} "
                        '(expected "type name")',
                    )
                ptype, pname = decl
                vals, i = _value(path, toks, i + 1)
                if ptype not in PARAM_TYPES:
                    warn(path, f"line {toks[i - 1].line}: unknown parameter type {ptype!r} for {pname!r}")
                d.params[pname] = Param(ptype, pname, vals)
        out.append(d)
    return out


def read_directives(path: Path, base_dir: Path, depth: int = 0) -> list[Directive]:
    """Parse a file and splice in Include / Import files (relative to the main file's folder)."""
    if depth > 16:
        raise fail(path, "Include nesting deeper than 16 (a cycle?)")
    text = Path(path).read_bytes().decode("utf-8", errors="replace")
    out: list[Directive] = []
    for d in parse(path, text):
        if d.name in ("Include", "Import"):
            inc = base_dir / d.args[0]
            if not inc.is_file():
                raise fail(path, f"line {d.line}: included file {d.args[0]!r} not found")
            out.extend(read_directives(inc, base_dir, depth + 1))
        else:
            out.append(d)
    return out
