"""Backend (b) of the task planner (section III-B): any OpenAI-compatible chat-completions server.

The paper calls GPT-4o; here any server that speaks POST <base_url>/chat/completions plugs in: a local
llama.cpp (`llama-server`), Ollama or vLLM, or a hosted model. Standard library only (urllib).

    from t2f_lite.planning.llm import http_backend
    backend = http_backend("http://127.0.0.1:8080/v1", model="qwen2.5-7b-instruct")
    plan("Fold the T-shirt in thirds", backend=backend)

Base URL and model come from the arguments or the environment (T2F_LLM_BASE_URL, T2F_LLM_MODEL);
the API key only from the environment variable named by `api_key_env` (OPENAI_API_KEY by default),
read at each call and never printed, logged or put into an exception message (server text quoted in
an error is scrubbed of it). Connection errors, HTTP 429 and 5xx are retried with exponential backoff;
a timeout is not retried (the whole reply must arrive within about `timeout_s`, however slowly the
server drips it). Whatever the server answers is just text to the planner: its validator
(planner.parse_plan) rejects anything outside the sub-task grammar.
"""
from __future__ import annotations

import http.client
import json
import logging
import os
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
from typing import Callable

log = logging.getLogger(__name__)

BASE_URL_ENV = "T2F_LLM_BASE_URL"
MODEL_ENV = "T2F_LLM_MODEL"
MAX_REPLY_BYTES = 1_000_000  # a chat reply of a plan is a few kB; more is a broken or hostile server
_SNIPPET = 160


class LLMError(RuntimeError):
    """The language-model server could not give an answer (down, timed out, nonsense reply)."""


def chat_url(base_url: str) -> str:
    """The chat-completions endpoint of a base URL.

    'http://host:8080' -> 'http://host:8080/v1/chat/completions'; 'http://host:8080/v1' ->
    'http://host:8080/v1/chat/completions'; a URL already ending in /chat/completions is kept.
    """
    if not isinstance(base_url, str) or not base_url.strip():
        raise ValueError("base_url must be a non-empty string such as http://127.0.0.1:8080/v1")
    url = base_url.strip()
    parts = urllib.parse.urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise ValueError(f"base_url must be an http:// or https:// URL with a host, got {url!r}")
    path = parts.path.rstrip("/")
    if not path.endswith("/chat/completions"):
        path = (path or "/v1") + "/chat/completions"
    return urllib.parse.urlunsplit((parts.scheme, parts.netloc, path, parts.query, ""))


def _scrub(text: str, secret: str | None) -> str:
    text = str(text)
    if secret:
        text = text.replace(secret, "[redacted]")
    return text


def _snippet(raw: bytes | str, secret: str | None) -> str:
    text = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
    text = " ".join(_scrub(text, secret).split())
    return repr(text[:_SNIPPET] + ("..." if len(text) > _SNIPPET else ""))


def _check_messages(messages: object) -> list[dict]:
    if not isinstance(messages, (list, tuple)) or not messages:
        raise ValueError("messages must be a non-empty list of {'role': ..., 'content': ...} dicts")
    for i, m in enumerate(messages):
        if not (isinstance(m, dict) and m.get("role") in ("system", "user", "assistant")
                and isinstance(m.get("content"), str)):
            raise ValueError(f"message {i} must be a dict with role system|user|assistant and a string "
                             f"content, got {m!r}"[:300])
    return [{"role": m["role"], "content": m["content"]} for m in messages]


def _content(raw: bytes, url: str, secret: str | None) -> str:
    """choices[0].message.content of an OpenAI chat-completions reply, or LLMError."""
    try:
        reply = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise LLMError(f"the server at {url} did not answer JSON (reply starts {_snippet(raw, secret)})") from None
    if isinstance(reply, dict) and "error" in reply and "choices" not in reply:
        err = reply["error"]
        msg = err.get("message", err) if isinstance(err, dict) else err
        raise LLMError(f"the server at {url} answered an error: {_snippet(str(msg), secret)}")
    try:
        content = reply["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        keys = sorted(reply)[:8] if isinstance(reply, dict) else type(reply).__name__
        raise LLMError(f"the server at {url} answered JSON without choices[0].message.content (an "
                       f"OpenAI chat-completions reply was expected); got {keys}") from None
    if not isinstance(content, str):
        raise LLMError(f"the server at {url} answered a non-text message content "
                       f"({type(content).__name__}); a text reply was expected")
    if not content.strip():
        raise LLMError(f"the server at {url} answered an empty message content")
    return _scrub(content, secret)


def _read_reply(response, limit: int, deadline: float, url: str, timeout_s: float) -> bytes:
    """Up to `limit` bytes of the reply body, read in chunks; LLMError once `deadline` has passed.

    The socket timeout bounds each read only, so a server dripping bytes would otherwise keep the
    call open indefinitely; here the whole reply must arrive within timeout_s of the request.
    """
    chunks, n = [], 0
    while n < limit:
        if time.monotonic() > deadline:
            raise LLMError(f"the server at {url} did not answer within {timeout_s:g} s (timeout: "
                           f"the reply was still arriving after {n} bytes)")
        chunk = response.read1(min(65536, limit - n))
        if not chunk:
            break
        chunks.append(chunk)
        n += len(chunk)
    return b"".join(chunks)


def http_backend(base_url: str | None = None, model: str | None = None,
                 api_key_env: str = "OPENAI_API_KEY", timeout_s: float = 30.0, retries: int = 3,
                 backoff_s: float = 0.5, max_reply_bytes: int = MAX_REPLY_BYTES,
                 temperature: float = 0.0, max_tokens: int = 512) -> Callable[[list], str]:
    """Backend (b): a callable messages -> text that POSTs to an OpenAI-compatible server.

    Request: POST chat_url(base_url), JSON {"model", "messages", "temperature", "max_tokens"},
    header "Authorization: Bearer <key>" when the variable `api_key_env` is set.
    Retries (at most `retries` more attempts, waits backoff_s * 2**k, or the server's Retry-After up
    to 10 s) on connection errors, 429 and 5xx. LLMError on: server down, timeout, other HTTP
    errors, a reply over max_reply_bytes, non-JSON, a wrong schema, empty content.
    """
    base_url = base_url if base_url is not None else os.environ.get(BASE_URL_ENV)
    model = model if model is not None else os.environ.get(MODEL_ENV)
    if not base_url:
        raise ValueError(f"no server: pass base_url or set {BASE_URL_ENV} "
                         "(e.g. http://127.0.0.1:8080/v1 for llama.cpp, http://127.0.0.1:11434/v1 for Ollama)")
    if not model or not isinstance(model, str):
        raise ValueError(f"no model name: pass model or set {MODEL_ENV}")
    url = chat_url(base_url)
    if not isinstance(api_key_env, str) or not api_key_env:
        raise ValueError("api_key_env must name an environment variable, e.g. OPENAI_API_KEY")
    for name, v in (("timeout_s", timeout_s), ("backoff_s", backoff_s)):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not v >= 0 or v != v or v == float("inf"):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if timeout_s <= 0:
        raise ValueError(f"timeout_s must be > 0 seconds, got {timeout_s!r}")
    if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
        raise ValueError(f"retries must be an integer >= 0, got {retries!r}")
    if not isinstance(max_reply_bytes, int) or max_reply_bytes < 1:
        raise ValueError(f"max_reply_bytes must be a positive integer, got {max_reply_bytes!r}")

    def backend(messages: list) -> str:
        body = json.dumps({"model": model, "messages": _check_messages(messages),
                           "temperature": temperature, "max_tokens": max_tokens}).encode("utf-8")
        key = os.environ.get(api_key_env) or None  # read per call, never kept in the closure
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if key:
            headers["Authorization"] = f"Bearer {key}"
        problem, retry_after = "", 0.0          # retry_after: the server's Retry-After of the last failure
        for attempt in range(retries + 1):
            if attempt:
                wait = retry_after or min(backoff_s * 2 ** (attempt - 1), 30.0)
                log.warning("LLM request to %s failed (%s); retry %d/%d in %.2f s",
                            url, problem, attempt, retries, wait)
                time.sleep(wait)
                retry_after = 0.0
            request = urllib.request.Request(url, data=body, headers=headers, method="POST")
            deadline = time.monotonic() + timeout_s
            try:
                with urllib.request.urlopen(request, timeout=timeout_s) as response:
                    declared = response.headers.get("Content-Length")
                    if declared and declared.isdigit() and int(declared) > max_reply_bytes:
                        raise LLMError(f"the server at {url} sent a reply of {int(declared)} bytes, over "
                                       f"the limit of {max_reply_bytes} bytes")
                    raw = _read_reply(response, max_reply_bytes + 1, deadline, url, timeout_s)
            except urllib.error.HTTPError as exc:
                status = exc.code
                try:
                    detail = _snippet(exc.read(2000), key)
                except Exception:  # the error body is only a courtesy
                    detail = "''"
                finally:
                    exc.close()
                if status == 429 or 500 <= status < 600:
                    problem = f"HTTP {status}"
                    ra = exc.headers.get("Retry-After") if exc.headers else None
                    retry_after = min(float(ra), 10.0) if ra and ra.replace(".", "", 1).isdigit() else 0.0
                    continue
                raise LLMError(f"the server at {url} answered HTTP {status}: {detail}") from None
            except (socket.timeout, TimeoutError):
                raise LLMError(f"the server at {url} did not answer within {timeout_s:g} s (timeout)") from None
            except urllib.error.URLError as exc:
                if isinstance(exc.reason, (socket.timeout, TimeoutError)):
                    raise LLMError(f"the server at {url} did not answer within {timeout_s:g} s "
                                   "(timeout)") from None
                problem = f"connection error: {_scrub(exc.reason, key)}"
                continue
            except (OSError, http.client.HTTPException) as exc:  # reset / closed mid-reply
                problem = f"connection error: {_scrub(type(exc).__name__ + ': ' + str(exc), key)}"
                continue
            if len(raw) > max_reply_bytes:
                raise LLMError(f"the server at {url} sent a reply over the limit of {max_reply_bytes} "
                               "bytes (a chat reply of a plan is a few kB)")
            return _content(raw, url, key)
        raise LLMError(f"the server at {url} is unreachable or failing after {retries + 1} attempt(s): "
                       f"{problem}")

    backend.__name__ = backend.__qualname__ = f"http_backend[{url}]"
    return backend
