"""The ``--model NAME[=CHECKPOINT][@LABEL]`` grammar."""

from __future__ import annotations

import pytest

from cmacf_viz.core.modelspec import (
    ModelSpec,
    ModelSpecError,
    assign_labels,
    checkpoint_tag,
    parse_model_spec,
    parse_model_specs,
)


@pytest.mark.parametrize(("text", "expected"), [
    ("cmacf", ModelSpec("cmacf")),
    ("cmacf=ck/a.safetensors", ModelSpec("cmacf", "ck/a.safetensors")),
    ("cmacf@mine", ModelSpec("cmacf", None, "mine", True)),
    ("grconvnet3=ck/x@y/epoch_17@official", ModelSpec("grconvnet3", "ck/x@y/epoch_17", "official", True)),
    (" ggcnn = w.pt @ best ", ModelSpec("ggcnn", "w.pt", "best", True)),
])
def test_parse(text: str, expected: ModelSpec) -> None:
    assert parse_model_spec(text) == expected


@pytest.mark.parametrize("text", ["", "=a.pt", "cmacf=", "cmacf@", "cmacf@a/b", "cmacf=x.pt@ "])
def test_parse_rejects(text: str) -> None:
    with pytest.raises(ModelSpecError, match="--model|label"):
        parse_model_spec(text)


def test_first_instance_keeps_the_name_later_ones_get_the_checkpoint() -> None:
    specs = parse_model_specs(["grconvnet3", "grconvnet3=ck/epoch_17_iou_0.96", "grconvnet3=other/epoch_17_iou_0.96",
                               "cmacf", "cmacf"])
    assert [s.label for s in specs] == ["grconvnet3", "grconvnet3·epoch_17_iou_0.96",
                                        "grconvnet3·other-epoch_17_iou_0.96", "cmacf", "cmacf·2"]
    assert len({s.label for s in specs}) == len(specs)


def test_explicit_labels_win_and_must_be_unique() -> None:
    specs = parse_model_specs(["cmacf=a.safetensors", "grconvnet3@cmacf"])
    assert [s.label for s in specs] == ["cmacf·a", "cmacf"]
    with pytest.raises(ModelSpecError, match="twice"):
        assign_labels(["cmacf@x", "ggcnn@x"])


def test_checkpoint_tag_drops_known_suffixes_only() -> None:
    assert checkpoint_tag("runs/a/epoch_3.safetensors") == "epoch_3"
    assert checkpoint_tag("ggcnn_epoch_23_cornell_statedict.pt") == "ggcnn_epoch_23_cornell_statedict"
    assert checkpoint_tag("epoch_17_iou_0.96") == "epoch_17_iou_0.96"
    assert str(parse_model_spec("a=b@c")) == "a=b@c"
