"""The generated reference pages of the docs site: the CLI (from hphjax.cli's argparse parser)
and the Python API (from the public names of hphjax/__init__.py).

docs/hooks.py calls these at every ``mkdocs build``, so neither page can drift from the code.
``python docs/gen_ref.py cli|api`` prints a page's Markdown.
"""

from __future__ import annotations

import argparse
import os
import sys

CLI_MARKER = "<!-- generated: cli reference -->"
API_MARKER = "<!-- generated: api reference -->"

# the API page's sections: public name -> its group (every name of hphjax.__all__ must be in
# one; tests/test_docs.py checks it)
API_GROUPS = {
    "Vehicles and simulators": ["load_vehicle", "presets", "Vehicle", "simulator",
                                "make_simulator", "Simulator", "Design", "ConfigError"],
    "Time response": ["simulate", "Trajectory"],
    "Hover trim": ["trim", "trimmed_design", "TrimResult"],
    "Exact stability (periodic orbit, Floquet multipliers)": [
        "floquet", "FloquetResult", "period_steps", "VERDICTS"],
    "Identified stability": ["identify", "spectral_radius", "Excitation", "excite",
                             "IdentifyOptions", "identify_excited", "match_exponents"],
    "Design parameters": ["PARAMETERS", "parse_params", "set_values", "get_values"],
    "Stability maps (sweeps)": ["make_grid", "Analysis", "FloquetOptions", "run_sweep",
                                "load_sweep", "ProgressBar"],
    "Gradients and tuning": ["sensitivity", "tune", "Constraints"],
    "Scripts": ["configure"],
}


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """Each subcommand's parser, in the order ``hphjax --help`` lists them."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _helps(parser: argparse.ArgumentParser) -> dict[str, str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return {a.dest: a.help or "" for a in action._choices_actions}
    return {}


def _cell(text: str) -> str:
    """One table cell: one line, Markdown's table and emphasis characters escaped."""
    text = " ".join(str(text).split())
    for ch, esc in (("|", "\\|"), ("*", "\\*"), ("<", "&lt;"), (">", "&gt;")):
        text = text.replace(ch, esc)
    return text


def _option_rows(parser: argparse.ArgumentParser) -> list[str]:
    fmt = parser._get_formatter()
    rows = ["| option | value | default | what it does |", "|---|---|---|---|"]
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        names = ", ".join(f"`{s}`" for s in a.option_strings) or f"`{a.dest}` (positional)"
        if a.choices is not None:
            value = " \\| ".join(f"`{c}`" for c in a.choices)
        elif a.nargs == 0:
            value = "(flag)"
        else:
            metavar = a.metavar or (a.dest.upper() if a.option_strings else a.dest)
            value = f"`{metavar}`" + (" ..." if a.nargs in ("+", "*") else "")
        if a.nargs == 0 or a.default in (None, argparse.SUPPRESS) or a.default == []:
            default = ""
        else:
            default = f"`{a.default}`"
        if a.required:
            default = "required"
        helptext = fmt._expand_help(a) if a.help else ""
        rows.append(f"| {names} | {value} | {default} | {_cell(helptext)} |")
    return rows


def cli_markdown() -> str:
    """Every subcommand of ``hphjax``: its one-line help, usage and options."""
    os.environ["COLUMNS"] = "100"  # argparse wraps usage lines at the terminal width
    from hphjax.cli import build_parser

    root = build_parser()
    helps = _helps(root)
    out = ["Every command below is one `hphjax` subcommand, rendered from its argparse "
           "definition at build time.", ""]
    out += ["| command | what it does |", "|---|---|"]
    out += [f"| [`hphjax {n}`](#hphjax-{n}) | {_cell(helps.get(n, ''))} |"
            for n in subparsers(root)]
    for name, sp in subparsers(root).items():
        out += ["", f"## `hphjax {name}` {{ #hphjax-{name} }}", "", _cell(helps.get(name, "")),
                ""]
        if sp.description:
            out += [_cell(sp.description), ""]
        out += ["```text", sp.format_usage().strip(), "```", ""]
        out += _option_rows(sp)
    return "\n".join(out) + "\n"


def api_entries() -> dict[str, tuple[str, str]]:
    """Public name -> (module, attribute) as hphjax/__init__.py exposes it."""
    import hphjax

    return dict(hphjax._API)


def api_markdown() -> str:
    """One section per group of `API_GROUPS`, one mkdocstrings entry per public name."""
    entries = api_entries()
    grouped = [n for names in API_GROUPS.values() for n in names]
    missing = sorted(set(entries) - set(grouped))
    groups = dict(API_GROUPS, **({"Other": missing} if missing else {}))
    out = []
    for title, names in groups.items():
        out += [f"## {title}", ""]
        for name in names:
            if name not in entries:
                raise KeyError(f"docs/gen_ref.py: {name} is not a public name of hphjax")
            mod, attr = entries[name]
            out += [f"### `hphjax.{name}` {{ #hphjax.{name} }}", "",
                    f"Defined as `{mod}.{attr}`.", "",
                    f"::: {mod}.{attr}", "    options:", "      show_root_heading: false",
                    "      show_root_toc_entry: false",
                    "      heading_level: 4", ""]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else "cli"
    sys.stdout.write(cli_markdown() if which == "cli" else api_markdown())
