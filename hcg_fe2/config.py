# SPDX-License-Identifier: MIT
"""TOML run configurations: loading, ``--set key=value`` overrides and strict schema checks.

Owns the generic mechanics of configuration files shared by ``hcg-fe2 run``, ``rve`` and
``fe2``: a schema is a nested dict of allowed keys (``None`` = any value, a dict = a table with
its own keys, ``[dict]`` = an array of tables, :class:`Gone` = a removed key, refused with
the name of its replacement). Unknown keys are refused with the list of allowed
ones, before any work. Does not own what the entries mean (each runner does).
"""
from __future__ import annotations

import argparse

import copy
import tomllib
from pathlib import Path

from hcg_fe2.errors import InputError

ANY = None


class Gone:
    """Schema entry of a key that no longer exists: check_schema refuses it with ``message``
    (one line naming the key that replaces it)."""

    def __init__(self, message: str):
        self.message = message

    def __repr__(self) -> str:
        return f"Gone({self.message!r})"


def load_toml(path) -> dict:
    """Read a TOML file; InputError naming the file on a missing file or a syntax error."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"configuration file {str(path)!r} does not exist")
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"configuration file {str(path)!r}: {err}") from None


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(config: dict, overrides) -> dict:
    """Apply ``key.sub=value`` overrides (value parsed as a TOML literal, else a string).

    ``bc.1.uz.velocity=-10`` addresses the second ``[[bc]]`` table. Returns a new dict.
    """
    out = copy.deepcopy(config)
    for item in overrides or []:
        if "=" not in item:
            raise InputError(f"--set {item!r} must have the form key=value (e.g. solver.duration=0.01)")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        node = out
        for i, part in enumerate(parts[:-1]):
            if isinstance(node, list):
                try:
                    node = node[int(part)]
                except (ValueError, IndexError):
                    raise InputError(f"--set {item!r}: {'.'.join(parts[:i + 1])} is not an index of a list") from None
            else:
                node = node.setdefault(part, {})
            if not isinstance(node, (dict, list)):
                raise InputError(f"--set {item!r}: {'.'.join(parts[:i + 1])} is not a table")
        last = parts[-1]
        if isinstance(node, list):
            raise InputError(f"--set {item!r}: cannot replace a whole list entry")
        node[last] = _parse_value(text.strip())
    return out


def check_schema(config, schema, where: str = "") -> None:
    """Refuse unknown keys (recursively), naming the key, its place and the allowed keys."""
    if schema is ANY:
        return
    if isinstance(schema, Gone):
        raise InputError(schema.message)
    if isinstance(schema, list):
        if not isinstance(config, list):
            raise InputError(f"{where or 'configuration'} must be an array of tables ([[{where}]])")
        for i, item in enumerate(config):
            check_schema(item, schema[0], f"{where}[{i}]")
        return
    if not isinstance(config, dict):
        raise InputError(f"{where or 'configuration'} must be a table")
    for key, value in config.items():
        if key not in schema:
            allowed = ", ".join(sorted(k for k, v in schema.items() if not isinstance(v, Gone)))
            raise InputError(f"unknown key {key!r} in {where or 'the configuration'}; allowed: {allowed}")
        check_schema(value, schema[key], f"{where}.{key}" if where else key)


def options_from_table(cls, table, where: str):
    """An options dataclass ``cls`` from a configuration table; unknown keys raise InputError
    naming ``where`` and the allowed fields (the dataclass validates the values)."""
    table = dict(table or {})
    check_schema(table, {name: ANY for name in cls.__dataclass_fields__}, where)
    return cls(**table)


def require(config: dict, key: str, where: str):
    """Value of a required key, or InputError naming it."""
    if key not in config:
        raise InputError(f"missing {key!r} in {where}")
    return config[key]


def steps_argument(text: str) -> int:
    """argparse type of ``--max-steps``: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} must be an integer >= 0") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be an integer >= 0")
    return value


def add_run_command(subparsers, name: str, help: str, func, *, example: str, restartable: bool = False):
    """Register a run-style subcommand of ``hcg-fe2`` — the one way every runner registers.

    Arguments: ``config`` (TOML), ``--outdir``, ``--set KEY=VALUE`` (repeatable; ``example`` shows
    one), and for ``restartable`` runs ``--restart DIR``, ``--max-steps N`` and ``--force``.
    Returns the subparser (for extra arguments).
    """
    p = subparsers.add_parser(name, help=help)
    p.add_argument("config", nargs="?" if restartable else None, default=None,
                   help="configuration (TOML, schema in docs/configuration.md)")
    p.add_argument("--outdir", default=None, required=not restartable, help="output folder")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help=f"override a configuration entry, e.g. --set {example} (repeatable)")
    if restartable:
        p.add_argument("--restart", default=None, metavar="DIR", help="resume the run in DIR from its checkpoint")
        p.add_argument("--max-steps", type=steps_argument, default=None,
                       help="stop after this many steps/increments in total (testing)")
        p.add_argument("--force", action="store_true",
                       help="restart even with --set/config changes that alter the physics")
    p.set_defaults(func=func)
    return p
