"""Names and texts of a model reach generated C, XML and TOML: escaped, or refused by name."""

import tomllib
from csv import reader as csv_reader

import pytest

from cosim.cli import main
from cosim.export import ExportError, build

INJECTION = "'P */ __attribute__((used)) static int injected; /*'"


def write(path, text):
    path.write_text(text)
    return path


def test_a_class_name_that_would_escape_a_c_comment_is_refused(tmp_path, capsys):
    source = write(tmp_path / "inj.mo", f"""package {INJECTION}
  model M
    Real x(start=1);
    output Real y = x;
  equation
    der(x) = -x;
  end M;
end {INJECTION};
""")
    with pytest.raises(ExportError, match="cannot export class .*plain identifiers"):
        build(f"{INJECTION}.M", 2, tmp_path / "out", source=source)
    assert main(["build", f"{INJECTION}.M", "--source", str(source), "--out", str(tmp_path / "out")]) == 2
    assert "is not a class name rehab-cosim can build" in capsys.readouterr().err  # (refused as typed)
    assert not list((tmp_path / "out").rglob("*.fmu"))


def test_quoted_variable_names_survive_c_xml_toml_and_csv(tmp_path):
    r"""'y\t' (a backslash and a t, as Modelica's quoted identifiers allow), '*/' and '?'."""
    source = write(tmp_path / "names.mo", r"""model Names
  Real x(start=1) "a description with <xml> & a */ comment end";
  output Real 'y\t' = x;
  output Real 'c*/d??=' = 2*x;
equation
  der(x) = -x;
end Names;
""")
    names = ["'y\\t'", "'c*/d??='"]
    for version in (2, 3):
        fmu = build("Names", version, tmp_path / "out", source=source).path
        ports = tomllib.loads(fmu.with_suffix(".toml").read_text())["outputs"]
        assert sorted(sum(ports.values(), [])) == sorted(names)
        csv = tmp_path / f"names{version}.csv"
        assert main(["simulate", str(fmu), "--stop-time", "0.1", "--out", str(csv)]) == 0
        header, first = csv.read_text().splitlines()[:2]
        assert next(csv_reader([header])) == ["time", *names]
        assert [float(v) for v in first.split(",")] == [0.0, 1.0, 2.0]


def test_a_description_xml_cannot_carry_is_refused_naming_the_variable(tmp_path):
    source = write(tmp_path / "ctl.mo", 'model Ctl\n  Real x(start=1) "bad\x01";\n'
                                        '  output Real y = x;\nequation\n  der(x) = -x;\nend Ctl;\n')
    with pytest.raises(ExportError, match=r"Ctl: the description of 'x' contains a character XML cannot carry"):
        build("Ctl", 2, tmp_path / "out", source=source)
