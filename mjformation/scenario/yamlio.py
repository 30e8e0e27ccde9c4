"""Reading scenario files: bounded, regular files only, parsed with a safe YAML loader.

The loader is PyYAML's safe one (libyaml's when available) with standard merge keys
(`<<: *defaults`) and no duplicate keys; files above MAX_FILE_BYTES, devices, FIFOs and sockets are
refused before they are read, merge bombs past MAX_MERGED copied pairs and alias bombs past
MAX_NODES values (`copy_bounded`) are refused too. Errors are `ScenarioError`s naming the file.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import yaml

from ..schema import ScenarioError, shorten

MAX_FILE_BYTES = 10_000_000  # a scenario of 10,000 robots is about 1 MB


def read_yaml(path: str | Path) -> Any:
    """Parse a scenario file: a regular file of at most MAX_FILE_BYTES, in UTF-8 (or UTF-16 with
    its byte-order mark), standard YAML with anchors, aliases and merge keys, no duplicate keys."""
    path = Path(path)
    data = _read_bounded(path)
    try:
        return yaml.load(data, Loader=Loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        tab = _tab_indented_line(data)
        if "tab" in problem and tab is not None:
            where, problem = f"line {tab}", "indented with a tab; YAML indents with spaces only (replace the tab by spaces)"
        raise ScenarioError(where, f"invalid YAML: {problem}", str(path)) from None
    except (RecursionError, ValueError, OverflowError) as exc:
        raise ScenarioError("", f"invalid YAML: {type(exc).__name__}: {str(exc)[:120]}", str(path)) from None


def _tab_indented_line(data: bytes) -> int | None:
    """The number of the first line whose indentation holds a tab, if any."""
    for number, line in enumerate(data.splitlines(), 1):
        indent = line[: len(line) - len(line.lstrip(b" \t"))]
        if b"\t" in indent and line.strip():
            return number
    return None


def _read_bounded(path: Path) -> bytes:
    """The bytes of a regular file, refusing devices, FIFOs and sockets (which never end or block
    for ever) and files above MAX_FILE_BYTES before reading them."""
    try:  # O_NONBLOCK: opening a FIFO must not wait for a writer; regular files ignore it
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except FileNotFoundError:
        raise ScenarioError("", "no such file", str(path)) from None
    except OSError as exc:
        raise ScenarioError("", f"cannot read: {exc.strerror or exc}", str(path)) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError("", f"is not a regular file ({_file_kind(info.st_mode)})", str(path))
        if info.st_size > MAX_FILE_BYTES:
            raise _too_big(path)
        with os.fdopen(fd, "rb") as fh:
            fd = None  # closed by fh
            data = fh.read(MAX_FILE_BYTES + 1)  # bounded: a file may grow, or lie about its size
    except OSError as exc:
        raise ScenarioError("", f"cannot read: {exc.strerror or exc}", str(path)) from None
    finally:
        if fd is not None:
            os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        raise _too_big(path)
    return data


def _too_big(path: Path) -> ScenarioError:
    return ScenarioError("", f"is larger than {MAX_FILE_BYTES:,} bytes: not a scenario file", str(path))


def _file_kind(mode: int) -> str:
    kinds = {stat.S_ISDIR: "a directory", stat.S_ISFIFO: "a FIFO", stat.S_ISCHR: "a character device",
             stat.S_ISBLK: "a block device", stat.S_ISSOCK: "a socket"}
    return next((name for test, name in kinds.items() if test(mode)), "not a plain file")



MAX_NODES = 2_000_000  # a scenario of 100,000 robots has about 10^6 values
MAX_MERGED = 1_000_000  # key-value pairs that merge keys may copy: about what a 10 MB file holds

_MERGE_TAG = "tag:yaml.org,2002:merge"


class Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """The safe loader (libyaml's when available: fast, and it refuses absurd nesting), with
    standard merge keys (`<<: *defaults`), refusing duplicate keys: like unknown keys, a key
    written twice is a mistake, not the last one's win. A key that a merge brings in is not a
    duplicate: the mapping's own keys override merged ones, and earlier merge sources later ones."""

    def __init__(self, stream):
        super().__init__(stream)
        self.merged_budget = MAX_MERGED  # over the whole document
        self._flattened: set[int] = set()  # mapping nodes whose merges are resolved
        self._flattening: set[int] = set()  # ... and those being resolved (a merge cycle)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
        return yaml.constructor.BaseConstructor.construct_mapping(self, node, deep=deep)

    def flatten_mapping(self, node):
        """Check `node`'s own keys for duplicates and resolve its merge keys in place: its own
        pairs, then those of its merge sources that it does not override. A key is kept once,
        however many sources repeat it, so chained merges cannot grow a mapping beyond its
        distinct keys; all merges together copy at most MAX_MERGED pairs."""
        if id(node) in self._flattened:
            return
        self._flattening.add(id(node))
        own, sources = [], []
        for key_node, value_node in node.value:
            if key_node.tag == _MERGE_TAG:
                sources.extend(self._merge_sources(node, value_node))
            else:
                if key_node.tag == "tag:yaml.org,2002:value":  # the `=` key: a plain string
                    key_node.tag = "tag:yaml.org,2002:str"
                own.append((key_node, value_node))
        self._refuse_duplicates(own)
        if sources:
            node.value = self._merged(node, own, sources) + own  # constructed in order: own keys win
        self._flattening.discard(id(node))
        self._flattened.add(id(node))

    def _merge_sources(self, node, value_node) -> list:
        """The pair lists that a `<<:` value brings in, in order of precedence."""
        listed = value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]
        out = []
        for source in listed:
            if not isinstance(source, yaml.MappingNode):
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark,
                    f"a merge key (<<) takes a mapping or a list of mappings, found a {source.id}",
                    source.start_mark)
            if id(source) in self._flattening:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark,
                    "a mapping merges itself (<<: an alias of a mapping that contains it)", source.start_mark)
            self.flatten_mapping(source)
            out.append(source.value)
        return out

    def _merged(self, node, own, sources) -> list:
        keys = {_node_key(k) for k, _ in own}
        merged = []
        for pairs in sources:
            for key_node, value_node in pairs:
                key = _node_key(key_node)
                if key not in keys:
                    keys.add(key)
                    merged.append((key_node, value_node))
        self.merged_budget -= len(merged)
        if self.merged_budget < 0:
            raise yaml.constructor.ConstructorError(
                None, None, f"merge keys copy more than {MAX_MERGED:,} values (a YAML merge bomb?)", node.start_mark)
        return merged

    def _refuse_duplicates(self, pairs) -> None:
        seen = set()
        for key_node, _ in pairs:
            key = self.construct_object(key_node)
            try:
                duplicate = key in seen
            except TypeError:
                continue  # an unhashable key: the constructor reports it
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {shorten(key)!r}", key_node.start_mark)
            seen.add(key)


def _node_key(node) -> tuple:
    """What identifies a mapping key at the node level: a scalar's tag and text, else the node."""
    return (node.tag, node.value) if isinstance(node, yaml.ScalarNode) else ("", id(node))


Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, Loader.construct_mapping)


def copy_bounded(x, budget: list | None = None):
    """Copy parsed YAML, refusing alias bombs (shared nodes expand on copy: count every node)."""
    budget = budget if budget is not None else [MAX_NODES]
    budget[0] -= 1
    if budget[0] < 0:
        raise ScenarioError("", f"the scenario has more than {MAX_NODES:,} values (a YAML alias bomb?)")
    if isinstance(x, dict):
        return {k: copy_bounded(v, budget) for k, v in x.items()}
    if isinstance(x, list):
        return [copy_bounded(v, budget) for v in x]
    return x

