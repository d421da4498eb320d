"""The command line reads cleanly: help without markup, parser leftovers or sentences broken
mid-line, parse errors as one line that says where the options are listed, and progress
that is whole lines when sent to a file."""

import pytest

from marlmpc.cli import main
from marlmpc.cli.app import one_line
from marlmpc.cli.helptext import flat_args, paragraphs


def _help(capsys, monkeypatch, argv) -> str:
    monkeypatch.setenv("COLUMNS", "240")  # wide enough that no help text needs wrapping
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert not info.value.code
    return capsys.readouterr().out


def test_docstrings_become_paragraphs_without_markup():
    assert paragraphs("a first\n    continued ``x``\n\nsecond") == "a first continued 'x'\n\nsecond"
    doc = "Do it.\n\n    Args:\n        cpu: 'all' or\n            'auto'.\n        seed: a seed.\n"
    assert flat_args(doc) == "Do it.\n\nArgs:\n    cpu: 'all' or 'auto'.\n    seed: a seed."


@pytest.mark.parametrize("argv", [["eval", "--help"], ["train", "landing_mlp", "--help"]])
def test_help_has_no_markup_leftovers_or_broken_sentences(capsys, monkeypatch, argv):
    text = _help(capsys, monkeypatch, argv)
    assert "``" not in text and "{None}|" not in text and "(default: )" not in text
    # Each option's help is one line at this width: a line never starts mid-sentence.
    assert "(one free core, so that two jobs use two cores) or a core index" in text or (
        "'phased' (rollouts on one free core, updates on every core) or a core index" in text
    )


def test_train_help_claims_no_default_preset(capsys, monkeypatch):
    text = _help(capsys, monkeypatch, ["train", "--help"])
    assert "(default: jaxmarl_simple_spread" not in text and "landing_mpc_robust" in text


def test_a_parse_error_is_one_line_pointing_to_the_presets_help(capsys):
    with pytest.raises(SystemExit) as info:
        main(["train", "landing_mlp", "--ppo.learning-rate", "3"])
    message = str(info.value.code)
    assert message == (
        "marlmpc train: Unrecognized options: --ppo.learning-rate, 3;"
        " see marlmpc train landing_mlp --help"
    )
    with pytest.raises(SystemExit) as info:
        main(["eval", "landing_mpc", "--epsiodes", "3"])
    assert "(did you mean --episodes?)" in str(info.value.code)
    with pytest.raises(SystemExit) as info:
        main(["eval", "landing_mpc", "--episodes", "many"])
    assert str(info.value.code).startswith("marlmpc eval: Value error: Error parsing --episodes")
    assert "╭" not in capsys.readouterr().err


def test_one_line_reads_tyros_box():
    box = (
        "╭─ Unrecognized options ─────╮\n│ Unrecognized options: --x │\n│ ───────── │\n"
        "│ Perhaps you meant:        │\n│     --y INT               │\n│ ───────── │\n"
        "│ For full helptext, run p --help │\n╰────────────────╯\n"
    )
    assert one_line(box) == "Unrecognized options: --x (did you mean --y?)"


def test_progress_sent_to_a_file_is_whole_lines_and_a_hint_only_where_it_applies(capsys):
    from marlmpc.cli.training import LIN_ERR_STREAK, LIN_ERR_WARN, ProgressBar
    from marlmpc.mappo.presets import load_preset

    config = load_preset("landing_mpc_prior", {"ppo": {"n_worlds": 4, "rollout_length": 8}})
    row = {"world_steps_per_s": 1.0, "success_rate": 0.5, "level": 1.0, "episode_return": 0.0}
    with ProgressBar(config, hint=None, every_s=3600, terminal=False) as bar:
        for step in range(1, LIN_ERR_STREAK + 3):
            bar(32 * step, {**row, "lin_err_rms": 2 * LIN_ERR_WARN})
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("landing_mpc_prior: compiling")
    # the first iteration, the warning, the last iteration: nothing in between, no flag named
    assert len(lines) == 4 and "/" in lines[1] and lines[-1].startswith("landing_mpc_prior: 224/")
    assert "warning:" in lines[2] and "--" not in lines[2] and lines[2].endswith("the policy")
