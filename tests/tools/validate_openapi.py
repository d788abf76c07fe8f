#!/usr/bin/env python3
"""Validates api/openapi.yaml as an OpenAPI 3.1 document."""
import sys
import yaml
from openapi_spec_validator import validate

with open(sys.argv[1]) as f:
    doc = yaml.safe_load(f)
validate(doc)
paths = doc.get('paths', {})
print(f'openapi.yaml valid: {len(paths)} paths')
