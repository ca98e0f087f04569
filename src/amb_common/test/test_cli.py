"""amb_common.cli, the one frame of every command line: bad input is one line and exit code 2 (returned, never
a traceback), ``--json`` is strict JSON with non-finite numbers written as null, ``--plots`` draws on Agg."""
import json
import math

import numpy as np
import pytest

from amb_common import cli, reporting
from amb_common.profiles import ProfileError


class MalformedFile(Exception):
    pass


@cli.command('demo', MalformedFile)
def demo(argv=None, *, fail=None):
    ap = cli.ArgumentParser(prog='demo')
    ap.add_argument('--rate-hz', type=cli.positive_float, default=1.0)
    args = ap.parse_args(argv)
    if fail is not None:
        raise fail
    return None if args.rate_hz == 1.0 else 7


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.endswith('\n'), err
    return err


def test_a_profile_error_is_one_line_naming_the_parameter_and_exit_code_2(capsys):
    assert demo([], fail=ProfileError('mass_kg', 'must be a finite number > 0, got -1')) == 2
    assert _one_line(capsys) == "demo: error: parameter 'mass_kg': must be a finite number > 0, got -1\n"


def test_a_tools_own_bad_input_error_is_refused_the_same_way(capsys):
    assert demo([], fail=MalformedFile('x.csv: line 3 has 2 columns, expected 3')) == 2
    assert _one_line(capsys) == 'demo: error: x.csv: line 3 has 2 columns, expected 3\n'


def test_argparse_errors_and_help_become_the_returned_exit_code(capsys):
    assert demo(['--rate-hz', '0']) == 2
    assert _one_line(capsys) == "demo: error: argument --rate-hz: must be a finite number > 0, got '0'\n"
    assert demo(['--help']) == 0
    assert 'usage: demo' in capsys.readouterr().out


def test_the_body_s_exit_code_passes_through_and_none_is_0():
    assert demo([]) == 0
    assert demo(['--rate-hz', '3']) == 7


def test_any_other_error_is_not_hidden():
    """A bug is a traceback, not a one-line refusal: only bad input is mapped to exit code 2."""
    with pytest.raises(ZeroDivisionError):
        demo([], fail=ZeroDivisionError('a bug'))


def _strict(text: str):
    def refuse(constant):
        raise AssertionError(f'{constant} in the JSON')
    return json.loads(text, parse_constant=refuse)


def test_write_json_nulls_non_finite_numbers_explicitly(tmp_path):
    document = {'nan': math.nan, 'inf': np.float64(np.inf), 'list': np.array([1.0, -np.inf, 2.5]),
                'int': np.int64(3), 'complex': 1.0 - 2.0j, 'nested': [{'x': float('nan')}]}
    path = tmp_path / 'out.json'
    cli.write_json(path, document)
    text = path.read_text()
    assert _strict(text) == {'nan': None, 'inf': None, 'list': [1.0, None, 2.5], 'int': 3,
                             'complex': {'re': 1.0, 'im': -2.0}, 'nested': [{'x': None}]}
    assert text.endswith('}\n') and text.startswith('{\n  "nan": null')        # the one style: indent 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.json']         # atomic: no .part left


def test_write_json_refuses_what_json_cannot_hold(tmp_path):
    with pytest.raises(TypeError):
        cli.write_json(tmp_path / 'out.json', {'a set': {1, 2}})
    assert not (tmp_path / 'out.json').exists()


def test_one_writer_for_every_json_file():
    assert cli.write_json is reporting.write_json and cli.json_text is reporting.json_text


def test_write_json_to_stdout(capsys):
    cli.write_json('-', {'x': math.inf})
    assert _strict(capsys.readouterr().out) == {'x': None}


def test_pyplot_draws_on_the_file_only_agg_back_end(tmp_path):
    plt = cli.pyplot()
    import matplotlib
    assert matplotlib.get_backend().lower() == 'agg'
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    fig.savefig(tmp_path / 'p.png')
    plt.close(fig)
    assert (tmp_path / 'p.png').stat().st_size > 0
