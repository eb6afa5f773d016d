"""Checks of a user's YAML text before Drake parses it: its size, and no key given twice.

Drake's parser reads a file whole (a 50 MB scenario was parsed before any limit applied) and
lets the last of two equal keys win silently (a second ``robot:`` turned the KUKA scenario into
an Allegro one). :func:`read_yaml_text` bounds the file before reading it; :func:`check_unique_keys`
composes the text (PyYAML's node graph, no values built, aliases shared) and refuses a mapping
that holds a key twice, naming the key and its line.
"""

from __future__ import annotations

import os

import yaml

from .errors import UserError
from .files import quote

#: The largest scenario or sweep-spec file read [bytes] (the shipped ones are 1-3 kB).
MAX_YAML_BYTES = 1_000_000
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_yaml_text(path, where: str, *, max_bytes: int = MAX_YAML_BYTES) -> str:
    """The text of the YAML file ``path``, refused (:class:`UserError`) before it is read if it is
    larger than ``max_bytes``, and if it is not UTF-8 text or has a key twice."""
    try:
        size = os.stat(path).st_size
        if size > max_bytes:
            raise UserError(f"{where}: the file has {size} bytes, more than the {max_bytes} a YAML input may hold")
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise UserError(f"{where}: cannot read it ({e.strerror or e})") from None
    if len(data) > max_bytes:  # (it grew since the stat)
        raise UserError(f"{where}: the file has more than the {max_bytes} bytes a YAML input may hold")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise UserError(f"{where}: not UTF-8 text (byte {e.start})") from None
    check_unique_keys(text, where)
    return text


def check_unique_keys(text: str, where: str) -> None:
    """Raise :class:`UserError` if a mapping in the YAML ``text`` holds a key twice (a merge key
    ``<<`` may repeat). Text that is not valid YAML passes: the parser proper reports it."""
    try:
        root = yaml.compose(text, Loader=_LOADER)
    except yaml.YAMLError:
        return
    seen, stack = set(), [root] if root is not None else []
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            keys = {}
            for key, value in node.value:
                if isinstance(key, yaml.ScalarNode) and key.value != "<<":
                    if key.value in keys:
                        raise UserError(f"{where}: line {key.start_mark.line + 1}: the key {quote(repr(key.value), 80)} "
                                        f"appears twice in one mapping (first on line {keys[key.value]}); give it once")
                    keys[key.value] = key.start_mark.line + 1
                stack.append(value)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)
