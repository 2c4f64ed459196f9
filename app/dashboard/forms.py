"""Forms: Panel widgets generated from the pydantic configs the API validates with.

Each field's widget, choices and limits come from the model's JSON schema (an enum or a list of an enum is a
Select or a MultiChoice, `maxItems` bounds the choice, minimum/maximum are stated in the help tooltip; a nested
model, such as a user body, is one line of KEY=VALUE pairs as on the command line), so a value the model starts
to accept appears in the form without a dashboard change. The widgets do not clamp: the API validates, and its
422 names the field on the page.
"""

import functools

import panel as pn

from app.dashboard import compute

FIELD_WIDTH = 240
# JSON-schema limits -> how the help tooltip states them.
LIMIT_SIGNS = (("exclusiveMinimum", ">"), ("minimum", "≥"), ("exclusiveMaximum", "<"), ("maximum", "≤"))


def css(name):
    """The CSS class the browser tests find a widget or pane by."""
    return [f"gaiarel-{name}"]


@functools.cache
def _schema(model) -> dict:
    """The model's JSON schema, built once (read only)."""
    return model.model_json_schema()


def field_schema(model, name) -> dict:
    """One field's JSON schema; an optional field's (anyOf with null) merged with its non-null alternative, and
    `nullable` set."""
    schema = dict(_schema(model)["properties"][name])
    options = schema.pop("anyOf", None) or [schema]
    present = [option for option in options if option.get("type") != "null"]
    merged = {**schema, **present[0]} if len(present) == 1 else {**schema, "anyOf": present}
    return {**merged, "nullable": len(present) < len(options)}


def field_choices(model, name) -> list | None:
    """The values a field (or each item of a list field) may take, from its schema's enum; None when free."""
    schema = field_schema(model, name)
    return (schema.get("items") or {}).get("enum") or schema.get("enum")


def _nested_models(model, name) -> list[dict]:
    """The JSON schemas of the model(s) a nested field holds (one, a list of them, or a union of models)."""
    definitions = _schema(model).get("$defs", {})
    item = field_schema(model, name)
    item = item.get("items", item)
    return [definitions[option["$ref"].rsplit("/", 1)[1]] for option in item.get("anyOf", [item]) if "$ref" in option]


def nested_properties(model, name) -> dict:
    """The properties of the model(s) a nested field holds, merged; {} for a field of plain values."""
    return {key: value for nested in _nested_models(model, name) for key, value in nested["properties"].items()}


def _number(text: str):
    try:
        return int(text)
    except ValueError:
        return float(text)


def spec_value(model, name, text: str):
    """One nested model from the command line's form 'KEY=VALUE,...' (numbers unless the key is text), a list of
    it for a list field, [] or None when empty; ValueError naming an item that is not KEY=VALUE of a known key.
    The API validates the values."""
    is_list = field_schema(model, name).get("type") == "array"
    if not text.strip():
        return [] if is_list else None
    properties, values = nested_properties(model, name), {}
    for item in text.split(","):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or key not in properties:
            raise ValueError(f"{compute.field_label(name)}: {item.strip()!r} is not KEY=VALUE with KEY one of "
                             f"{', '.join(properties)}")
        try:
            values[key] = value if properties[key].get("type") == "string" else _number(value)
        except ValueError:
            raise ValueError(f"{compute.field_label(name)}: {key} must be a number, got {value!r}") from None
    return [values] if is_list else values


def limits_text(schema: dict) -> str:
    """'> 0, ≤ 1' from a field's schema ('' without limits)."""
    limits = [f"{sign} {schema[key]:g}" for key, sign in LIMIT_SIGNS if key in schema]
    if "maxItems" in schema:
        limits.append(f"at most {schema['maxItems']}")
    return ", ".join(limits)


def field_help(model, name) -> str:
    """The field's description with its limits."""
    description = model.model_fields[name].description or name.replace("_", " ")
    limits = limits_text(field_schema(model, name))
    return f"{description} [allowed: {limits}]" if limits else description


def field_widget(model, name, prefix, value=None, choices=None):
    """The widget of one field: its default (or `value`), label with unit, help with limits; choices from the
    schema unless given (e.g. the built-in catalogues of a free-text catalog field)."""
    field, schema = model.model_fields[name], field_schema(model, name)
    if value is None and not field.is_required():
        value = field.get_default(call_default_factory=True)
    choices = list(choices if choices is not None else field_choices(model, name) or ())
    common = {"label": compute.field_label(name), "css_classes": css(f"{prefix}-{name.replace('_', '-')}"),
              "width": FIELD_WIDTH}
    kind = schema.get("type")
    nested = nested_properties(model, name)
    if nested:
        required = _nested_models(model, name)[0].get("required", ())
        return pn.widgets.TextInput(value="", placeholder=",".join(f"{key}=…" for key in required),
                                    description=f"{field_help(model, name)}; KEY=VALUE,… of {', '.join(nested)}",
                                    **common)
    if choices and kind == "array":
        return pn.widgets.MultiChoice(value=list(value), options=choices, max_items=schema.get("maxItems"),
                                      description=field_help(model, name), **common)
    if choices:
        return pn.widgets.Select(value=value, options=choices, description=field_help(model, name), **common)
    if kind == "boolean":  # a checkbox has no description: `with_help` adds a tooltip icon
        return pn.widgets.Checkbox(value=bool(value), **common)
    if kind in ("integer", "number") and not schema["nullable"]:
        widget = pn.widgets.IntInput if kind == "integer" else pn.widgets.FloatInput
        return widget(value=value, description=field_help(model, name), **common)
    return pn.widgets.TextInput(value="" if value is None else str(value), description=field_help(model, name),
                                **common)


def field_value(model, name, widget):
    """A widget's value for the request body: a nested model parsed (`spec_value`), an optional number's empty
    text null and other text a float; ValueError for text that is neither."""
    value = widget.value
    if not isinstance(widget, pn.widgets.TextInput):
        return value
    if nested_properties(model, name):
        return spec_value(model, name, value)
    if field_schema(model, name).get("type") in ("integer", "number"):
        return None if not value.strip() else float(value)
    return value


def with_help(model, name, widget):
    """A checkbox with its field's help as a tooltip icon beside it; any other widget as it is."""
    if isinstance(widget, pn.widgets.Checkbox):
        return pn.Row(widget, pn.widgets.TooltipIcon(value=field_help(model, name)))
    return widget


class ConfigForm:
    """The widgets of a config model's fields, in the model's order (`field_widget`), with the dashboard's own
    `defaults` (required fields have none in the model) and `choices`."""

    def __init__(self, model, prefix, defaults=None, choices=None, skip=()):
        defaults, choices = defaults or {}, choices or {}
        self.model = model
        self.widgets = {name: field_widget(model, name, prefix, defaults.get(name), choices.get(name))
                        for name in model.model_fields if name not in skip}

    def body(self) -> dict:
        """{field: value} of every widget; ValueError for text that is not readable (`field_value`)."""
        return {name: field_value(self.model, name, widget) for name, widget in self.widgets.items()}

    def layout(self) -> list:
        return [with_help(self.model, name, widget) for name, widget in self.widgets.items()]
