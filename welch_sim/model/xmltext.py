"""A tiny deterministic XML writer (2-space indent, attributes in the given order)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from xml.sax.saxutils import quoteattr


def num(x: float) -> str:
    """A number with up to 15 significant digits, no trailing zeros, no ``-0``."""
    x = float(x)
    if abs(x) < 1e-14:
        return "0"
    return f"{x:.15g}"


def vec(values: Iterable[float]) -> str:
    """Space-separated numbers (see :func:`num`)."""
    return " ".join(num(v) for v in values)


@dataclasses.dataclass
class Element:
    """An XML element: tag, ordered attributes, children, optional comment above it."""

    tag: str
    attrs: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    children: list[Element] = dataclasses.field(default_factory=list)
    comment: str | None = None

    def add(self, tag: str, *attrs: tuple[str, object], comment: str | None = None) -> Element:
        """Append a child element and return it."""
        child = Element(tag, [(k, _attr(v)) for k, v in attrs if v is not None], comment=comment)
        self.children.append(child)
        return child

    def render(self, indent: int = 0) -> list[str]:
        pad = "  " * indent
        lines = []
        if self.comment is not None:
            lines.append(f"{pad}<!-- {self.comment} -->")
        attrs = "".join(f" {k}={quoteattr(v)}" for k, v in self.attrs)
        if not self.children:
            lines.append(f"{pad}<{self.tag}{attrs}/>")
            return lines
        lines.append(f"{pad}<{self.tag}{attrs}>")
        for c in self.children:
            lines.extend(c.render(indent + 1))
        lines.append(f"{pad}</{self.tag}>")
        return lines


def _attr(v: object) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return num(v)
    return vec(v)  # type: ignore[arg-type]


def document(root: Element, header: str | None = None) -> str:
    """Render a whole document, with an optional leading comment."""
    lines = []
    if header is not None:
        lines.append(f"<!-- {header} -->")
    lines.extend(root.render())
    return "\n".join(lines) + "\n"
