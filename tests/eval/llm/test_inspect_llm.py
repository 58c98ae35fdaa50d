"""inspect_log --llm: every exchange with its system prompt (TAP-LGX's memory), prompt, reply, repairs."""

from eval import inspect_log
from eval.logs.writer import EpisodeLogger


def test_the_llm_exchanges_are_printed_with_their_system_prompt(tmp_path, capsys):
    path = tmp_path / "episode.mcap"
    with EpisodeLogger(path) as log:
        log.llm(
            1.0,
            {
                "step": 1,
                "system": "I am a smart robot.\nMemory:\n[prior Week 1, Monday 00:00] target on Sofa_3",
                "prompt": "Which object from [Sofa, Mug] should I go towards?",
                "reply": '{"object": "Sofa"}',
                "choices": ["Sofa", "Mug"],
                "repairs": {"not_json": 0, "nothing_visible": 2},
            },
        )
        log.llm(2.0, {"step": None, "asked": False, "choices": [], "repairs": {"nothing_visible": 1}})
        log.llm(3.0, {"prompt": "rank them", "reply": "Sofa_3", "repairs": {}})
    out = inspect_log.format_llm(path)
    assert "    system: I am a smart robot.\n      Memory:\n      [prior Week 1, Monday 00:00] target on Sofa_3" in out
    assert "prompt: Which object from [Sofa, Mug]" in out and "repairs: {'nothing_visible': 2}" in out
    assert "[2.0 s] (no request)\n    repairs: {'nothing_visible': 1}" in out
    assert "[3.0 s]\n    prompt: rank them\n    reply: Sofa_3\n    repairs: none" in out
