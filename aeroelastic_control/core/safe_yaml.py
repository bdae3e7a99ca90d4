"""YAML for user input (scenario files, ``--set`` values): safe, bounded, and with YAML 1.2 numbers.

* Safe: only plain data (PyYAML's ``SafeLoader``); ``!!python/...`` tags are refused.
* Numbers: YAML 1.1 reads ``1e6`` and ``2.5e3`` (an exponent without a dot or
  without a sign) as text; YAML 1.2 and every user read them as numbers.
  :class:`UserLoader` does too.
* Bounded: a document whose nodes, once aliases are expanded, number more than
  :data:`MAX_NODES` (an "alias bomb": a few lines that expand to billions of
  values) is refused before it is built, as are a recursive alias and
  nesting deeper than :data:`MAX_DEPTH`.
* Errors: one line, naming where (:func:`load`).
"""

from __future__ import annotations

import re
from typing import IO, Any

import yaml

from aeroelastic_control.core.errors import ConfigError

MAX_NODES = 1_000_000
"""Largest number of YAML nodes a document may expand to (aliases counted as often as they are used)."""
MAX_DEPTH = 64
"""Deepest nesting of lists and mappings a document may have."""


class UserLoader(yaml.SafeLoader):
    """``SafeLoader`` that also reads YAML 1.2 exponent floats (``1e6``, ``2.5e3``, ``-2E-3``) as numbers.

    YAML 1.1 (PyYAML's default) needs a dot and a signed exponent (``1.0e+6``).
    """


UserLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"))


def expanded_size(root: yaml.Node, limit: int = MAX_NODES) -> int:
    """Number of nodes under ``root`` with aliases expanded, counted up to ``limit + 1``.

    Raises :class:`ConfigError` for a recursive alias (a node that contains itself).
    """
    sizes: dict[int, int] = {}
    active: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            active.discard(key)
            total = 1 + sum(sizes[id(c)] for c in _children(node))
            sizes[key] = min(total, limit + 1)
            continue
        if key in sizes:
            continue
        if key in active:
            raise ConfigError("recursive YAML alias (a value that contains itself)")
        active.add(key)
        if len(active) > MAX_DEPTH:  # ``active`` is the path from the root
            raise ConfigError(f"values nested more than {MAX_DEPTH} levels deep")
        stack.append((node, True))
        for child in _children(node):
            if id(child) in active:
                raise ConfigError("recursive YAML alias (a value that contains itself)")
            if id(child) not in sizes:
                stack.append((child, False))
    return sizes[id(root)]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def one_line(exc: Exception) -> str:
    """A YAML error (several lines with context marks) as one line."""
    return " ".join(str(exc).split())


def load(stream: str | IO[str], where: str) -> Any:
    """The one YAML document in ``stream``, parsed with :class:`UserLoader` and bounded in size.

    Raises :class:`ConfigError` starting with ``where`` for invalid YAML, a
    forbidden tag, a recursive alias or a document larger than :data:`MAX_NODES`.
    """
    loader = UserLoader(stream)
    loader.name = where  # error marks name the file or option, not "<unicode string>"
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        try:
            size = expanded_size(node)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if size > MAX_NODES:
            raise ConfigError(f"{where}: the YAML document expands to more than {MAX_NODES} values "
                              "(aliases counted each time they are used); refused")
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML: {one_line(exc)}") from None
    except RecursionError:
        raise ConfigError(f"{where}: values nested too deeply (at most {MAX_DEPTH} levels)") from None
    finally:
        loader.dispose()
