"""The LLM baselines' shared parts: a client for local LLM servers (Ollama or any OpenAI-compatible
server) with a response cache, the paper's prompts (docs/reference/llm_baselines.md), and the
ranking methods built on them."""
