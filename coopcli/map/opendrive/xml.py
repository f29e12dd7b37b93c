"""Pass 1: parse an OpenDRIVE file (or a Lanelet2 OSM file) safely into an element tree, and typed attribute access.

Parsing goes through `defusedxml` (entity expansion and external entities are refused), so a
hostile file cannot blow up memory or read local files. Every failure becomes a
`MapFormatError` with a clear message; the reader adds the file path. Namespaces (OpenDRIVE
1.6+ may declare one) are stripped from tags so later passes can match plain names.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import defusedxml
import defusedxml.ElementTree as DET

from coopcli.errors import MapFormatError

_MISSING = object()
_ROOT_NAMES = {"OpenDRIVE": "an OpenDRIVE", "osm": "a Lanelet2 OSM"}


def parse_xml(data: bytes, root_tag: str = "OpenDRIVE") -> ET.Element:
    """Parse `data` into its root element, which must be `<{root_tag}>` (namespaces stripped).

    Raises MapFormatError for malformed or truncated XML (with line/column), entity
    declarations (entity bombs) or external references, and another root element.
    """
    try:
        root = DET.fromstring(data, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    except defusedxml.EntitiesForbidden as exc:
        raise MapFormatError(
            f"XML declares entities ({exc.name!r}); refused (possible entity-expansion bomb)"
        ) from None
    except defusedxml.ExternalReferenceForbidden:
        raise MapFormatError("XML references an external entity; refused") from None
    except defusedxml.DefusedXmlException as exc:
        raise MapFormatError(f"unsafe XML refused: {exc}") from None
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (None, None))
        reason = str(exc).split(":")[0]
        raise MapFormatError(
            f"not well-formed XML (truncated or malformed): {reason} at line {line}, column {col}"
        ) from None
    except (ValueError, UnicodeDecodeError) as exc:  # e.g. bad encoding declaration
        raise MapFormatError(f"not readable XML: {exc}") from None
    for el in root.iter():
        if isinstance(el.tag, str) and el.tag.startswith("{"):
            el.tag = el.tag.split("}", 1)[1]
    if root.tag != root_tag:
        kind = _ROOT_NAMES.get(root_tag, f"a <{root_tag}>")
        raise MapFormatError(f"not {kind} file: root element is <{root.tag}>, expected <{root_tag}>")
    return root


def attr_str(el: ET.Element, name: str, where: str, default: object = _MISSING) -> str:
    """Attribute `name` of `el` as text; MapFormatError naming `where` if required and absent."""
    v = el.get(name)
    if v is None:
        if default is _MISSING:
            raise MapFormatError(f"<{el.tag}> lacks required attribute {name!r}", where=where)
        return default  # type: ignore[return-value]
    return v.strip()


def to_float(text: str, what: str, where: str) -> float:
    """Parse a finite float; MapFormatError naming the attribute otherwise."""
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise MapFormatError(f"{what} is not a number: {text!r}", where=where) from None
    if not math.isfinite(v):
        raise MapFormatError(f"{what} is not a finite number: {text!r}", where=where)
    return v


def attr_float(el: ET.Element, name: str, where: str, default: object = _MISSING) -> float:
    """Attribute `name` of `el` as a finite float (required unless `default` is given)."""
    v = el.get(name)
    if v is None or (v.strip() == "" and default is not _MISSING):
        if default is _MISSING:
            raise MapFormatError(f"<{el.tag}> lacks required attribute {name!r}", where=where)
        return default  # type: ignore[return-value]
    return to_float(v, f"<{el.tag}> attribute {name!r}", where)


def poly_coeffs(el: ET.Element, where: str, names: tuple[str, ...] = ("a", "b", "c", "d")) -> tuple[float, ...]:
    """Cubic polynomial coefficients of a record (all required)."""
    return tuple(attr_float(el, n, where) for n in names)
