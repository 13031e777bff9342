"""Copies of config/'s node params files with some parameters changed, for tests."""
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def edited_config(tmp_path, changes: dict):
    """A copy of config/'s node YAML files under tmp_path with ``{file: {parameter: value}}`` set.

    A dotted name sets a nested parameter (``'runup.scale': 2.0``) and keeps its neighbours.
    """
    out = tmp_path / 'config'
    out.mkdir()
    for path in (ROOT / 'config').glob('*.yaml'):
        (out / path.name).write_text(path.read_text())
    for name, params in changes.items():
        doc = yaml.safe_load((out / name).read_text())
        values = next(iter(doc.values()))['ros__parameters']   # the key is /**/<node name>
        for param, value in params.items():
            *parents, leaf = param.split('.')
            section = values
            for key in parents:
                section = section.setdefault(key, {})
            section[leaf] = value
        (out / name).write_text(yaml.safe_dump(doc))
    return out
