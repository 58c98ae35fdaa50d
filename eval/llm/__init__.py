"""The LLM baselines' shared parts: a client for local LLM servers (Ollama or any OpenAI-compatible
server) with a response cache, and the paper's prompts (docs/reference/llm_baselines.md); the methods
that use them are in `eval/methods/llm.py`."""
