"""The validation report (``jaxsph validate all --out DIR``, ``jaxsph validate --report DIR``):
made from the case JSON files alone; failed cases shown as failed; bad files one-line errors."""

import json

import pytest

from jaxsph import validation
from jaxsph.cli import main
from jaxsph.errors import InputError
from jaxsph.validation import report

PROV = {"git_commit": "abc1234", "jaxsph": "0.1.0", "jax": "0.4.x", "numpy": "2.x", "cpu": "Test CPU",
        "cpu_count": 2, "dtype": "float32", "date": "2026-12-24 12:00 UTC"}


def _write(d, name, **fields):
    res = {"case": name, "metric": "max |u - u_exact| / u_max", "error": 0.004, "tolerance": 0.01,
           "passed": True, "reference_text": report.REFERENCES[name], "wall_s": 12.0, "provenance": PROV}
    res.update(fields)
    (d / f"{name}.json").write_text(json.dumps(res))


def test_every_case_has_a_reference():
    assert set(report.REFERENCES) == set(validation.CASES)


def test_report_from_json_files(tmp_path):
    _write(tmp_path, "couette", error=0.05, passed=False)
    _write(tmp_path, "poiseuille")
    _write(tmp_path, "dipole_pair", provenance=dict(PROV, dtype="float64", date="2026-12-24 12:05 UTC"),
           error=3e-7, tolerance=1e-6, reference=0.98)  # a case's own "reference" number is left alone
    report.write_report(str(tmp_path))
    text = (tmp_path / "report.md").read_text()
    assert "2 of 3 cases passed" in text
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    # CASES order: poiseuille, couette, ..., dipole_pair
    assert [r.split("|")[1].strip() for r in rows[1:4]] == ["poiseuille", "couette", "dipole_pair"]
    assert "**no**" in rows[2] and "0.05" in rows[2] and "Morris" in rows[2]
    assert "| yes |" in rows[1]
    # shared provenance listed once, the differing dtype per case
    assert "* git_commit: abc1234" in text and "* cpu: Test CPU" in text
    assert "| case | dtype |" in text and "| dipole_pair | float64 |" in text
    assert "* date: 2026-12-24 12:00 UTC to 2026-12-24 12:05 UTC" in text
    assert "closed-form dipole" in rows[3]


def test_report_cli_regenerates_from_json_alone(tmp_path, capsys):
    _write(tmp_path, "hydrostatic")
    assert main(["validate", "--report", str(tmp_path)]) == 0
    assert "1 of 1 cases passed" in capsys.readouterr().out
    assert "| hydrostatic |" in (tmp_path / "report.md").read_text()


def test_failed_to_run_case_is_shown(tmp_path):
    _write(tmp_path, "taylor_green", metric=None, error=None, tolerance=None, passed=False,
           failure="UnstableRunError: NaN at step 10")
    text = report.render(report.load_results(str(tmp_path)))
    row = next(line for line in text.splitlines() if line.startswith("| taylor_green"))
    assert "**no**" in row and "failed to run: UnstableRunError" in row


@pytest.mark.parametrize("content, says", [("{not json", "not readable JSON"), ("[1, 2]", "expected a JSON object"),
                                           ('{"case": "couette", "error": 1}', "missing key(s) metric"),
                                           ('{"case": "c", "metric": "m", "error": 1, "tolerance": 1, "passed": "y"}',
                                            "'passed' must be true or false")])
def test_bad_json_is_one_line_input_error(tmp_path, capsys, content, says):
    _write(tmp_path, "poiseuille")
    (tmp_path / "couette.json").write_text(content)
    with pytest.raises(InputError, match="couette.json") as exc:
        report.load_results(str(tmp_path))
    assert says in str(exc.value) and "\n" not in str(exc.value)
    assert main(["validate", "--report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxsph validate: error:") and "couette.json" in err and "\n" not in err


def test_empty_or_missing_directory(tmp_path):
    with pytest.raises(InputError, match="no \\*.json"):
        report.load_results(str(tmp_path))
    with pytest.raises(InputError, match="not a directory"):
        report.load_results(str(tmp_path / "nope"))


@pytest.mark.parametrize("argv", [["validate", "all"], ["validate", "all", "--out", "X", "--set", "n=4"],
                                  ["validate"], ["validate", "couette", "--report", "X"]])
def test_cli_misuse_is_config_error(argv, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_run_all_path_with_one_fast_case(tmp_path):
    """The run path of ``validate all`` (run_all: JSON with provenance, then report.md) on dipole_pair."""
    results = report.run_all(str(tmp_path), cases=["dipole_pair"])
    assert results[0]["passed"]
    saved = json.loads((tmp_path / "dipole_pair.json").read_text())
    assert saved["case"] == "dipole_pair" and saved["passed"] and saved["reference_text"] == report.REFERENCES["dipole_pair"]
    prov = saved["provenance"]
    assert set(prov) >= {"git_commit", "jaxsph", "jax", "numpy", "cpu", "dtype", "date"}
    assert prov["dtype"] in ("float32", "float64") and prov["jaxsph"]
    text = (tmp_path / "report.md").read_text()
    assert "1 of 1 cases passed" in text and "| dipole_pair |" in text


def test_single_case_out_and_raising_case(tmp_path, monkeypatch, capsys):
    def boom(**kw):
        raise RuntimeError("broken on purpose")

    monkeypatch.setitem(validation.CASES, "boom", boom)
    res = report.run_case("boom", str(tmp_path))
    assert not res["passed"] and res["failure"] == "RuntimeError: broken on purpose"
    # one case through the CLI: its JSON is added, the report remade from both files
    assert main(["validate", "dipole_pair", "--out", str(tmp_path), "--quiet", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["case"] == "dipole_pair"
    text = (tmp_path / "report.md").read_text()
    assert "1 of 2 cases passed" in text and "failed to run: RuntimeError" in text
