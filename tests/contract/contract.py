"""The contract of api/openapi.yaml as a checker of real HTTP exchanges (Debian's python3-yaml and
python3-jsonschema only).

Contract(doc).check(exchange) returns the exchange's violations, each a string:
- the operation: the path matches a template and the method is one of its operations (HEAD
  counts as the GET); a path of the document with another method must be 405 with an `Allow`
  that lists exactly the document's methods (and HEAD with GET); an unknown path must be 404;
- the request: its body (media type and schema), its declared query and header parameters. A
  request the document rejects must not be answered 2xx (the server may refuse more than the
  document can say, e.g. a path id that does not exist, but never accept less);
- the response: a documented status (or its NXX range), every header the server sent declared
  for that response (framing headers aside) and every required one present, with values
  matching their schemas; the body's media type declared and the body matching its schema; an
  event stream parsed into events, each matching the stream's `contentSchema` items.
"""
import json
import re
from urllib.parse import parse_qsl, urlsplit

from jsonschema import Draft202012Validator, RefResolver

# Framing and connection management (RFC 9112; ranges are httplib's own): not part of the API.
FRAMING = {"content-type", "content-length", "transfer-encoding", "connection", "keep-alive",
           "accept-ranges", "date"}
METHODS = ("get", "put", "post", "delete", "options", "head", "patch", "trace")


def media_type(value):
    return (value or "").split(";")[0].strip().lower()


def accepts(accept, mt):
    """True if an entry of the Accept list (RFC 9110 §12.5.1) takes mt (q=0 refuses)."""
    for entry in accept.split(","):
        kind, *params = [p.strip().lower() for p in entry.split(";")]
        if any(p.replace(" ", "").startswith("q=") and float(p.split("=")[1] or 0) == 0 for p in params):
            continue
        if kind in ("*/*", mt, mt.split("/")[0] + "/*"):
            return True
    return False


def parse_events(text):
    """An event stream as an EventSource client parses it: [{id, event, data}], data as JSON."""
    events, current, data = [], {}, []
    for line in text.split("\n"):
        if line == "":
            if data or current:
                current["data"] = "\n".join(data)
                events.append(current)
            current, data = {}, []
            continue
        if line.startswith(":"):
            continue
        field, _, value = line.partition(":")
        value = value[1:] if value.startswith(" ") else value
        if field == "data":
            data.append(value)
        elif field in ("id", "event", "retry"):
            current[field] = value
    return events


class Contract:
    def __init__(self, doc):
        self.doc = doc
        self.resolver = RefResolver.from_schema(doc)
        self.templates = []
        for template, item in doc["paths"].items():
            pattern = "^" + re.sub(r"\\\{[^}]+\\\}", "([0-9a-f-]+)", re.escape(template)) + "$"
            self.templates.append((re.compile(pattern), template, item))

    def deref(self, node):
        while isinstance(node, dict) and "$ref" in node:
            _, node = self.resolver.resolve(node["$ref"])
        return node

    def errors(self, schema, value):
        v = Draft202012Validator(schema, resolver=self.resolver)
        return [f"{e.message[:200]} at {'/'.join(str(p) for p in e.absolute_path) or '/'}"
                for e in list(v.iter_errors(value))[:3]]

    def operation(self, method, path):
        for pattern, template, item in self.templates:
            if pattern.match(path):
                return template, item, item.get(method.lower())
        return None, None, None

    def check_request(self, op, item, query, headers, body):
        """The request's problems as the document sees them ([] if it is valid)."""
        problems = []
        params = [self.deref(p) for p in item.get("parameters", []) + op.get("parameters", [])]
        for p in params:
            if p["in"] == "query" and p["name"] in query:
                value = query[p["name"]]
                schema = self.deref(p.get("schema", {}))
                if schema.get("type") in ("number", "integer"):
                    try:
                        value = float(value) if schema["type"] == "number" else int(value)
                    except ValueError:
                        problems.append(f"query {p['name']}={value!r} is not a {schema['type']}")
                        continue
                problems += [f"query {p['name']}: {e}" for e in self.errors(schema, value)]
            elif p["in"] == "header" and p["name"].lower() in headers:
                problems += [f"header {p['name']}: {e}"
                             for e in self.errors(p.get("schema", {}), headers[p["name"].lower()])]
        spec = self.deref(op.get("requestBody")) if "requestBody" in op else None
        if spec is None:
            return problems
        if not body:
            if spec.get("required"):
                problems.append("request body required")
            return problems
        mt = media_type(headers.get("content-type"))
        content = spec.get("content", {})
        key = next((k for k in (mt, mt.split("/")[0] + "/*", "*/*") if k in content), None)
        media = content.get(key)
        if media is None:
            return problems + [f"request media type {mt!r} not in {sorted(spec.get('content', {}))}"]
        if key.endswith("json"):
            try:
                value = json.loads(body)
            except ValueError:
                return problems + ["request body is not JSON"]
            problems += [f"request body: {e}" for e in self.errors(media.get("schema", {}), value)]
        return problems

    def check(self, x):
        """x: method, target, request_headers (lower-case names), request_body (bytes), status,
        response_headers (list of (name, value)), response_body (bytes)."""
        out = []
        url = urlsplit(x["target"])
        method = x["method"].upper()
        template, item, op = self.operation("GET" if method == "HEAD" else method, url.path)
        status = x["status"]
        sent = {}
        for name, value in x["response_headers"]:
            sent.setdefault(name.lower(), value)
        where = f"{method} {template or url.path} -> {status}"
        if template is None:
            if status != 404:
                out.append(f"{where}: an unknown path must be 404")
            return out + self.check_problem(where, sent, x["response_body"], method == "HEAD")
        if op is None:
            methods = {m.upper() for m in item if m in METHODS}
            if "GET" in methods:
                methods.add("HEAD")
            allow = {m.strip() for m in sent.get("allow", "").split(",") if m.strip()}
            if status != 405:
                out.append(f"{where}: a method the path does not have must be 405")
            elif allow != methods:
                out.append(f"{where}: Allow {sorted(allow)} != the document's {sorted(methods)}")
            return out + self.check_problem(where, sent, x["response_body"], method == "HEAD")
        query = dict(parse_qsl(url.query, keep_blank_values=True))
        request_problems = self.check_request(op, item, query, x["request_headers"], x["request_body"])
        if request_problems and 200 <= status < 300:
            out += [f"{where}: accepted a request the document rejects: {p}" for p in request_problems]
        responses = op.get("responses", {})
        key = next((k for k in (str(status), f"{status // 100}XX", "default") if k in responses), None)
        if key is None:
            return out + [f"{where}: status not documented (has {sorted(responses)})"]
        resp = self.deref(responses[key])
        declared = {n.lower(): self.deref(h) for n, h in (resp.get("headers") or {}).items()}
        for name, value in sent.items():
            if name in FRAMING:
                continue
            if name not in declared:
                out.append(f"{where}: header {name} not declared")
                continue
            schema = declared[name].get("schema", {})
            if schema.get("type") == "integer":
                try:
                    value = int(value)
                except ValueError:
                    out.append(f"{where}: header {name}={value!r} is not an integer")
                    continue
            out += [f"{where}: header {name}: {e}" for e in self.errors(schema, value)]
        for name, h in declared.items():
            if h.get("required") and name not in sent:
                out.append(f"{where}: required header {name} missing")
        content = resp.get("content") or {}
        body = x["response_body"]
        if method == "HEAD" or status == 304 or status == 204:
            if body:
                out.append(f"{where}: a body where there must be none")
            return out
        if not content:
            if body:
                out.append(f"{where}: a body the document does not declare")
            return out
        mt = media_type(sent.get("content-type"))
        media = content.get(mt)
        if media is None:
            return out + [f"{where}: media type {mt!r} not in {sorted(content)}"]
        accept = x["request_headers"].get("accept")
        if accept is not None and 200 <= status < 300 and not accepts(accept, mt):
            out.append(f"{where}: {mt} answered to Accept: {accept} (must be 406)")
        schema = media.get("schema", {})
        if mt.endswith("json"):
            try:
                value = json.loads(body)
            except ValueError:
                return out + [f"{where}: body is not JSON"]
            out += [f"{where}: {e}" for e in self.errors(schema, value)]
        elif mt == "text/event-stream":
            item_schema = (self.deref(schema).get("contentSchema") or {}).get("items")
            if item_schema is None:
                return out + [f"{where}: event stream without a contentSchema"]
            events = parse_events(body.decode("utf-8", "replace"))
            for e in events if x.get("complete", True) else events[:-1]:
                try:
                    parsed = {"id": int(e.get("id", "0")), "event": e.get("event", "message"),
                              "data": json.loads(e["data"])}
                except ValueError:
                    out.append(f"{where}: event {e.get('event')} id {e.get('id')}: data is not JSON")
                    continue
                out += [f"{where}: event {parsed['event']} #{parsed['id']}: {err}"
                        for err in self.errors(item_schema, parsed)]
        return out

    def check_problem(self, where, sent, body, head=False):
        if head:  # no body to a HEAD: the headers only
            return [] if body == b"" else [f"{where}: a body where there must be none"]
        if media_type(sent.get("content-type")) != "application/problem+json":
            return [f"{where}: not a problem+json answer"]
        try:
            value = json.loads(body)
        except ValueError:
            return [f"{where}: problem body is not JSON"]
        return [f"{where}: {e}" for e in self.errors({"$ref": "#/components/schemas/Problem"}, value)]


def load(path):
    import yaml
    with open(path) as f:
        return Contract(yaml.safe_load(f))
