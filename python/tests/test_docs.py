"""The Python examples of the README and of the package's docstrings run as written."""

import pathlib
import re

import steer

ROOT = pathlib.Path(__file__).resolve().parents[2]



def test_the_readme_and_guide_python_examples_run():
    for page in ["README.md", "docs/guides/python.md"]:
        code = re.findall(r"```python\n(.*?)```", (ROOT / page).read_text(), flags=re.S)
        assert code, f"{page} has a Python example"
        for block in code:
            exec(compile(block, page, "exec"), {})


def test_the_docstring_examples_run():
    import textwrap

    for module in [steer, steer.needle, steer.catheter, steer.stepwise, steer.tracing]:
        doc = module.__doc__ or ""
        if "Example::" not in doc:
            continue
        example = textwrap.dedent(doc.split("Example::", 1)[1]).strip()
        exec(compile(example, module.__name__, "exec"), {})


def test_the_class_docstring_examples_run():
    import inspect
    import textwrap

    ran = 0
    for name in steer.__all__:
        cls = getattr(steer, name)
        doc = (cls.__doc__ or "") if inspect.isclass(cls) else ""
        if "Example::" not in doc:
            continue
        example = textwrap.dedent(doc.split("Example::", 1)[1]).strip()
        exec(compile(example, f"steer.{name}", "exec"), {})
        ran += 1
    assert ran >= 1
