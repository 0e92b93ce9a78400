"""YAML reading for config files: safe, and a key given twice in one mapping is an error (PyYAML
would silently keep the last value)."""

from __future__ import annotations

from pathlib import Path

from .errors import ConfigError


def _loader():
    import yaml

    class StrictLoader(yaml.SafeLoader):
        """SafeLoader that refuses duplicated mapping keys."""

    def construct_mapping(loader, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:
                continue  # the base constructor reports an unhashable key itself
            if key in seen:
                raise ConfigError(f"line {key_node.start_mark.line + 1}: key {key!r} given twice "
                                  f"(first on line {seen[key] + 1}); expected each key once")
            seen[key] = key_node.start_mark.line
        return yaml.SafeLoader.construct_mapping(loader, node, deep)

    StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, construct_mapping)
    return StrictLoader


def load(text: str, where: str):
    """The YAML document in text; a syntax error or a duplicated key is a ConfigError naming `where`."""
    import yaml

    try:
        return yaml.load(text, Loader=_loader())  # noqa: S506 (a SafeLoader subclass)
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{where}: could not be parsed: {' '.join(str(e).split())}") from None


def check_file(path: str | Path) -> None:
    """ConfigError unless path is a YAML file with a non-empty mapping and no duplicated key (for readers
    that parse the file themselves)."""
    path = Path(path)
    if not path.is_file():
        return  # the reader reports a missing file itself
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: could not be read: {e}") from None
    data = load(text, str(path))
    if data is None:
        raise ConfigError(f"{path}: empty config file; expected a mapping of settings (see configs/)")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
