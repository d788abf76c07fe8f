#!/usr/bin/env python3
"""Structural check of api/openapi.yaml as an OpenAPI 3.1 document, with Debian's own
python3-yaml and python3-jsonschema only (no pip modules).

What it checks: the document's version and info; every path template and operation (known
methods, unique operationIds, responses with descriptions and valid status keys, every
{param} of the template declared as a required path parameter); every $ref resolves inside
the document; every schema is a valid JSON Schema 2020-12 (OpenAPI 3.1's dialect); every
`example` and `examples` value validates against the schema it sits beside, and every request
body and response media type has one.
usage: validate_openapi.py api/openapi.yaml
"""
import re
import sys

import yaml
from jsonschema import Draft202012Validator, RefResolver
from jsonschema.exceptions import SchemaError

METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}
STATUS = re.compile(r"^([1-5][0-9][0-9]|[1-5]XX|default)$")

with open(sys.argv[1]) as f:
    doc = yaml.safe_load(f)
resolver = RefResolver.from_schema(doc)
errors = []


def err(where, what):
    errors.append(f"{where}: {what}")


def deref(node):
    while isinstance(node, dict) and "$ref" in node:
        _, node = resolver.resolve(node["$ref"])
    return node


def walk_refs(node, where):
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str):
            if not ref.startswith("#/"):
                err(where, f"$ref {ref} points outside the document")
            else:
                try:
                    resolver.resolve(ref)
                except Exception as e:  # noqa: BLE001 - any resolution failure is a finding
                    err(where, f"$ref {ref} does not resolve ({e})")
        for k, v in node.items():
            walk_refs(v, f"{where}/{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            walk_refs(v, f"{where}/{i}")


def check_schema(schema, where, example_values=()):
    try:
        Draft202012Validator.check_schema(schema)
    except SchemaError as e:
        err(where, f"not a valid JSON Schema 2020-12: {e.message}")
        return
    v = Draft202012Validator(schema, resolver=resolver)
    for name, value in example_values:
        for e in v.iter_errors(value):
            err(where, f"example {name} does not match its schema: {e.message} at {list(e.absolute_path)}")
            break


def media_examples(media):
    out = []
    if "example" in media:
        out.append(("example", media["example"]))
    for name, ex in (media.get("examples") or {}).items():
        ex = deref(ex)
        if "value" in ex:
            out.append((name, ex["value"]))
    return out


if not str(doc.get("openapi", "")).startswith("3.1"):
    err("openapi", f"expected 3.1.x, got {doc.get('openapi')!r}")
info = doc.get("info") or {}
for key in ("title", "version"):
    if not isinstance(info.get(key), str):
        err("info", f"{key} missing")
walk_refs(doc, "#")

for name, schema in (doc.get("components", {}).get("schemas") or {}).items():
    examples = [("example", schema["example"])] if isinstance(schema, dict) and "example" in schema else []
    check_schema(schema, f"components/schemas/{name}", examples)

operation_ids = {}
paths = doc.get("paths") or {}
for template, item in paths.items():
    if not template.startswith("/"):
        err(template, "path does not start with /")
    names = set(re.findall(r"{([^}]+)}", template))
    common = [deref(p) for p in item.get("parameters", [])]
    for method, op in item.items():
        if method in ("parameters", "summary", "description", "servers"):
            continue
        where = f"{method.upper()} {template}"
        if method not in METHODS:
            err(where, "unknown method")
            continue
        oid = op.get("operationId")
        if oid is not None:
            if oid in operation_ids:
                err(where, f"operationId {oid} also on {operation_ids[oid]}")
            operation_ids[oid] = where
        params = common + [deref(p) for p in op.get("parameters", [])]
        declared = {p.get("name") for p in params if p.get("in") == "path"}
        for p in params:
            if p.get("in") not in ("path", "query", "header", "cookie"):
                err(where, f"parameter {p.get('name')} has in={p.get('in')!r}")
            if p.get("in") == "path" and p.get("required") is not True:
                err(where, f"path parameter {p.get('name')} must be required")
            if "schema" in p:
                check_schema(p["schema"], f"{where} parameter {p.get('name')}")
        for missing in names - declared:
            err(where, f"path parameter {{{missing}}} not declared")
        for extra in declared - names:
            err(where, f"path parameter {extra} not in the template")
        body = deref(op.get("requestBody")) if "requestBody" in op else None
        if body is not None:
            for mt, media in (body.get("content") or {}).items():
                if not media_examples(media):
                    err(where, f"request {mt} has no example")
                if "schema" in media:
                    check_schema(media["schema"], f"{where} request {mt}", media_examples(media))
        responses = op.get("responses") or {}
        if not responses:
            err(where, "no responses")
        for status, resp in responses.items():
            if not STATUS.match(str(status)):
                err(where, f"response key {status!r} is not a status code")
            resp = deref(resp)
            if not isinstance(resp.get("description"), str):
                err(where, f"response {status} has no description")
            for mt, media in (resp.get("content") or {}).items():
                if not media_examples(media):
                    err(where, f"response {status} {mt} has no example")
                if "schema" in media:
                    check_schema(media["schema"], f"{where} response {status} {mt}", media_examples(media))

if errors:
    for e in errors:
        print(e)
    print(f"openapi.yaml: {len(errors)} problems")
    sys.exit(1)
print(f"openapi.yaml valid: {len(paths)} paths")
