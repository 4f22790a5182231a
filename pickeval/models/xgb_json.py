"""Checking an XGBoost JSON model (``model.json``) in pure Python before XGBoost's loader sees it.

XGBoost's native loader trusts the tree arrays it reads: a child index out of range, a cycle
between nodes, a split on a feature the model does not have or a categories segment past the end of
its array make it read out of bounds, and the process dies of a segmentation fault (at load or at the
first prediction). The checks here make each of those a `ModelError` naming the tree, the node and
the fix: the booster is a gbtree of scalar-leaf trees, every array of a tree has ``num_nodes``
entries, a node's children are both leaves' ``-1`` or both nodes of the tree, every node is reached
exactly once from the root (no cycle, no orphan, no shared child) and its parent says so, split
indices are features of the model, categorical splits point inside the categories array, and the
tree counts agree. The checked bytes are the ones handed to XGBoost (`check_xgboost_model` returns
them), so the file cannot change between the check and the load.
"""

from __future__ import annotations

import itertools
import json
from typing import TYPE_CHECKING, Any

from pickeval.errors import ModelError

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["MAX_CATEGORY", "MAX_FEATURES", "MAX_NODES", "check_xgboost_model"]

MAX_FEATURES = 1 << 20
MAX_NODES = 1 << 24  # per tree; a depth-16 tree has 131,071
MAX_CATEGORY = 1 << 24  # a category is a bit in a set XGBoost allocates up to the largest one
_ROOT_PARENT = 2147483647  # what XGBoost stores as the root's parent
_NODE_ARRAYS = (
    "left_children",
    "right_children",
    "parents",
    "split_indices",
    "split_conditions",
    "default_left",
    "base_weights",
    "loss_changes",
    "sum_hessian",
)
_CATEGORY_ARRAYS = ("categories_nodes", "categories_segments", "categories_sizes")


class _Bad(ModelError):
    """One problem of the model, said in words; becomes the `ModelError` naming the file."""


def _int(value: Any, what: str, low: int, high: int) -> int:
    """``value`` (an int, or XGBoost's int written as a string) within ``[low, high]``."""
    if isinstance(value, str):
        try:
            value = int(value)
        except ValueError:
            value = None
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        msg = f"{what} is {value!r}, expected an integer in {low}..{high}"
        raise _Bad(msg)
    return value


def _object(value: Any, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        msg = f"{what} is missing or not an object"
        raise _Bad(msg)
    return value


def _ints(value: Any, what: str, length: int | None = None) -> list[int]:
    if not isinstance(value, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        msg = f"{what} is missing or not a list of integers"
        raise _Bad(msg)
    if length is not None and len(value) != length:
        msg = f"{what} has {len(value)} entries, expected {length} (num_nodes)"
        raise _Bad(msg)
    return value


def _numbers(value: Any, what: str, length: int) -> None:
    if not isinstance(value, list) or len(value) != length:
        msg = f"{what} is missing or has not {length} entries (num_nodes)"
        raise _Bad(msg)
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        msg = f"{what} holds entries that are not numbers"
        raise _Bad(msg)


def _check_structure(left: list[int], right: list[int], parents: list[int], where: str) -> list[bool]:
    """Each node reached exactly once from the root, its parent recorded; whether each is a leaf."""
    n = len(left)
    leaf = [False] * n
    seen = [False] * n
    seen[0] = True
    if parents[0] != _ROOT_PARENT and parents[0] != -1:
        msg = f"{where} node 0 (the root) has parent {parents[0]}"
        raise _Bad(msg)
    stack = [0]
    while stack:
        node = stack.pop()
        a, b = left[node], right[node]
        if a == -1 and b == -1:
            leaf[node] = True
            continue
        for child in (a, b):
            if not 0 < child < n:
                msg = f"{where} node {node} has child {child}, outside 1..{n - 1} (or one child only)"
                raise _Bad(msg)
            if seen[child]:
                msg = f"{where} node {child} is reached twice from the root (a cycle or a shared child)"
                raise _Bad(msg)
            if parents[child] != node:
                msg = f"{where} node {child} is a child of {node} but names {parents[child]} its parent"
                raise _Bad(msg)
            seen[child] = True
            stack.append(child)
    orphans = seen.count(False)
    if orphans:
        msg = f"{where} {orphans} node(s) are not reached from the root (e.g. {seen.index(False)})"
        raise _Bad(msg)
    return leaf


def _check_tree(tree: Any, index: int, num_feature: int) -> None:
    where = f"tree {index}:"
    tree = _object(tree, f"tree {index}")
    param = _object(tree.get("tree_param"), f"{where} tree_param")
    n = _int(param.get("num_nodes"), f"{where} num_nodes", 1, MAX_NODES)
    _int(param.get("size_leaf_vector", "1"), f"{where} size_leaf_vector (vector leaves)", 0, 1)
    left = _ints(tree.get("left_children"), f"{where} left_children", n)
    right = _ints(tree.get("right_children"), f"{where} right_children", n)
    parents = _ints(tree.get("parents"), f"{where} parents", n)
    splits = _ints(tree.get("split_indices"), f"{where} split_indices", n)
    for name in _NODE_ARRAYS[4:]:
        _numbers(tree.get(name), f"{where} {name}", n)
    types = _ints(tree.get("split_type", [0] * n), f"{where} split_type", n)
    leaf = _check_structure(left, right, parents, where)
    for node in range(n):
        if leaf[node]:
            continue
        if not 0 <= splits[node] < num_feature:
            msg = f"{where} node {node} splits on feature {splits[node]}, the model has {num_feature}"
            raise _Bad(msg)
        if types[node] not in (0, 1):
            msg = f"{where} node {node} has split_type {types[node]}, expected 0 or 1"
            raise _Bad(msg)
    categories = _ints(tree.get("categories", []), f"{where} categories")
    if any(not 0 <= c <= MAX_CATEGORY for c in categories):
        msg = f"{where} a category is outside 0..{MAX_CATEGORY}"
        raise _Bad(msg)
    nodes, segments, sizes = (_ints(tree.get(name, []), f"{where} {name}") for name in _CATEGORY_ARRAYS)
    if not len(nodes) == len(segments) == len(sizes):
        msg = f"{where} categories_nodes, categories_segments and categories_sizes differ in length"
        raise _Bad(msg)
    categorical = {node for node in range(n) if not leaf[node] and types[node] == 1}
    if set(nodes) != categorical or len(set(nodes)) != len(nodes):
        msg = f"{where} categories_nodes do not list each categorical split once"
        raise _Bad(msg)
    for node, start, size in zip(nodes, segments, sizes, strict=True):
        if start < 0 or size < 0 or start + size > len(categories):
            msg = f"{where} node {node}'s categories {start}..{start + size} lie outside 0..{len(categories)}"
            raise _Bad(msg)


def _check_model(data: Any, features: int) -> None:
    learner = _object(_object(data, "the model").get("learner"), "learner")
    params = _object(learner.get("learner_model_param"), "learner_model_param")
    num_feature = _int(params.get("num_feature"), "num_feature", 1, MAX_FEATURES)
    if num_feature != features:
        msg = f"num_feature is {num_feature}, its config lists {features} features"
        raise _Bad(msg)
    groups = max(1, _int(params.get("num_class", "0"), "num_class", 0, 1 << 16))
    _int(params.get("num_target", "1"), "num_target", 1, 1)
    for name in ("feature_names", "feature_types"):
        listed = learner.get(name, [])
        if not isinstance(listed, list) or (listed and len(listed) != num_feature):
            msg = f"{name} has not num_feature ({num_feature}) entries"
            raise _Bad(msg)
    booster = _object(learner.get("gradient_booster"), "gradient_booster")
    if booster.get("name") != "gbtree":
        msg = f"gradient_booster {booster.get('name')!r}, pickeval trains and reads 'gbtree' only"
        raise _Bad(msg)
    model = _object(booster.get("model"), "gradient_booster.model")
    trees = model.get("trees")
    if not isinstance(trees, list) or not trees:
        msg = "the model has no trees"
        raise _Bad(msg)
    count = _int(
        _object(model.get("gbtree_model_param"), "gbtree_model_param").get("num_trees"),
        "num_trees",
        0,
        1 << 30,
    )
    info = _ints(model.get("tree_info"), "tree_info", len(trees))
    if count != len(trees) or any(not 0 <= g < groups for g in info):
        msg = f"num_trees {count} and tree_info do not describe the {len(trees)} trees stored"
        raise _Bad(msg)
    indptr = _ints(model.get("iteration_indptr", [0, len(trees)]), "iteration_indptr")
    if (
        not indptr
        or indptr[0] != 0
        or indptr[-1] != len(trees)
        or any(a > b for a, b in itertools.pairwise(indptr))
    ):
        msg = "iteration_indptr does not run from 0 to the number of trees"
        raise _Bad(msg)
    cats = model.get("cats", {})
    if not isinstance(cats, dict) or any(cats.get(k) for k in ("enc", "feature_segments", "sorted_idx")):
        msg = (
            "the model carries a category encoding (of a data frame); pickeval trains on arrays, without one"
        )
        raise _Bad(msg)
    for index, tree in enumerate(trees):
        _check_tree(tree, index, num_feature)


def check_xgboost_model(path: Path, *, features: int, fix: str) -> bytearray:
    """The bytes of XGBoost JSON model ``path``, checked to be safe for XGBoost's loader (see the module
    doc) and to read ``features`` features; `ModelError` naming the problem and ``fix`` otherwise."""
    try:
        raw = path.read_bytes()
        data = json.loads(raw)
    except (OSError, ValueError) as err:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        msg = f"{path}: not an XGBoost JSON model ({type(err).__name__}); {fix}"
        raise ModelError(msg) from err
    except RecursionError as err:
        msg = f"{path}: not an XGBoost JSON model (nested too deep); {fix}"
        raise ModelError(msg) from err
    try:
        _check_model(data, features)
    except _Bad as err:
        msg = f"{path}: not a model XGBoost can safely load ({err}); {fix}"
        raise ModelError(msg) from err
    return bytearray(raw)
