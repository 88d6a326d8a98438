"""What the command-line tests check of a refused argument: exit status 2 and one line on stderr."""

import pytest


def exit_2(main, prog: str, argv: list[str], capsys) -> str:
    """Run ``main(argv)``, expect SystemExit(2) with one ``<prog>: error: ...`` line on stderr and
    nothing on stdout; returns that line."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    captured = capsys.readouterr()
    assert info.value.code == 2, captured
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    return lines[0]
