"""docs/service.md and README's "Running it for others" match the code: every setting with its default, every
API route with its method, and exactly the token-protected routes listed as such (read from the Settings model
and the app's OpenAPI route table)."""

import re

import pytest

from app.settings import LOOPBACK_HOSTS, Settings
from tests.app.conftest import REPO

SERVICE_MD = (REPO / "docs" / "service.md").read_text()
README = (REPO / "README.md").read_text()
RUNNING_FOR_OTHERS = README[README.index("## Running it for others"):README.index("\n## ", README.index(
    "## Running it for others") + 3)]


def _table(text: str, header: str) -> list[list[str]]:
    """The rows (cells) of the Markdown table under `header`."""
    lines = text[text.index(header):].splitlines()[2:]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines
            if line.startswith("|")][: next((i for i, line in enumerate(lines) if not line.startswith("|")),
                                              len(lines))]


SETTINGS_ROWS = {re.sub(r"`", "", row[0]): row[1] for row in _table(SERVICE_MD, "| variable | default | meaning |")}


def _env(name: str) -> str:
    return f"GAIAREL_{name.upper()}"


@pytest.mark.parametrize("name", list(Settings.model_fields))
def test_every_setting_is_documented_with_its_default(name):
    field = Settings.model_fields[name]
    assert _env(name) in SETTINGS_ROWS, f"{_env(name)} missing from docs/service.md, section Settings"
    cell = SETTINGS_ROWS[_env(name)]
    default = field.default
    if isinstance(default, bool):
        assert cell.startswith(str(default).lower()), cell
    elif isinstance(default, int | float):
        assert float(cell.replace(" ", "").replace(",", "")) == default, (name, cell)
    elif name == "trusted_hosts":
        assert cell == f"`{','.join(LOOPBACK_HOSTS)}`"
    elif default is None and name != "database_path":
        assert cell.startswith("unset"), (name, cell)


@pytest.mark.parametrize(("variable", "value"), re.findall(r"`(GAIAREL_[A-Z_]+)` \(([0-9.e]+)", RUNNING_FOR_OTHERS))
def test_the_readme_quotes_the_defaults(variable, value):
    name = variable.removeprefix("GAIAREL_").lower()
    assert float(value) == Settings.model_fields[name].default, variable


@pytest.fixture(scope="module")
def operations(tmp_path_factory):
    """{(METHOD, path): operation} of the app's /api routes (path parameters as the docs write them)."""
    from app.main import create_app

    tmp = tmp_path_factory.mktemp("docs")
    schema = create_app(Settings(data_dir=tmp, static_runs_dir=tmp / "none")).openapi()
    return {(method.upper(), re.sub(r"\{(run|study|selection)_id\}", "{id}", path)): operation
            for path, item in schema["paths"].items() if path.startswith("/api/")
            for method, operation in item.items()}


ROUTE_ROWS = {tuple(row[0].strip("`").split("?")[0].split(" ", 1)): row[1]
              for row in _table(SERVICE_MD, "| method and path | answer |")}


def test_the_route_table_lists_every_route_and_only_those(operations):
    assert set(ROUTE_ROWS) == set(operations)


def test_protected_routes_are_documented_as_such(operations):
    protected = {route for route, operation in operations.items() if operation.get("security")}
    assert {route for route, answer in ROUTE_ROWS.items() if "token if configured" in answer} == protected
    authentication = SERVICE_MD[SERVICE_MD.index("## Authentication"):]
    authentication = authentication[:authentication.index("\n## ")]
    written = {tuple(m.split(" ", 1)) for m in re.findall(r"`((?:POST|DELETE|GET) /api/[^`]*)`", authentication)}
    assert written == protected
    readme = {tuple(m.split(" ", 1)) for m in re.findall(r"`((?:POST|DELETE) /api/[^`]*)`", RUNNING_FOR_OTHERS)}
    assert readme == protected
