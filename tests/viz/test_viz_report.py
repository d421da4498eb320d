"""The report's HTML (lists as lists) and the names it gives runs."""

import shutil

from marlmpc.eval.runs import LoadedRun
from marlmpc.mappo.run import load_run_config
from marlmpc.resources import pretrained_dir
from marlmpc.viz.report import Block, to_html


def test_markdown_bullets_become_an_html_list_not_dashes_in_paragraphs():
    text = "\n".join(
        [
            "**T** (Success Rate: 1/2)",
            "",
            "- Offset at the end, all trials: **d** 0.1",
            "- Crashes by primary cause: ground 1",
            "",
            "| Trial | Result |",
            "|---|---|",
            "| T1 | Success |",
            "* a starred bullet",
        ]
    )
    page = to_html([Block("md", text)], "t")
    assert (
        "<ul><li>Offset at the end, all trials: <b>d</b> 0.1</li>"
        "<li>Crashes by primary cause: ground 1</li></ul>"
    ) in page
    assert "<ul><li>a starred bullet</li></ul>" in page
    assert "<p>-" not in page and "<p>*" not in page
    assert "<table><tr><th>Trial</th><th>Result</th></tr><tr><td>T1</td>" in page
    assert page.index("<p><b>T</b>") < page.index("<ul>") < page.index("<table>")


def _loaded(run_dir):
    return LoadedRun(run_dir, load_run_config(run_dir), None, {}, 1, {})


def test_a_shipped_policy_is_named_by_its_shipped_name_not_its_training_run(tmp_path):
    shipped = pretrained_dir() / "pe_mpc_256x2"
    config = load_run_config(shipped)
    assert config.name != "pe_mpc_256x2"  # it trained under another name
    assert _loaded(shipped).name == "pe_mpc_256x2"
    # A run directory of one's own keeps its config's name (snapshots are named by it).
    copy = tmp_path / "snapshot_123"
    shutil.copytree(shipped, copy, ignore=shutil.ignore_patterns("*.npz"))
    assert _loaded(copy).name == config.name
