"""A user's zenoh configuration file is closed by default: what it leaves out of listening and multicast scouting
is the project's default (one INFO line each), what it sets is kept, bad files name themselves, and the
command line takes the file or --mode/--listen/--connect, not both. No session is opened."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from planner.errors import InvalidInputError
from service.cli.main import main
from service.protocol.transport import DEFAULT_ENDPOINT, make_config

SECURE = Path(__file__).resolve().parent.parent / "examples" / "secure"


def _file(tmp_path, text: str, name: str = "zenoh.json5") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _added(caplog) -> list[str]:
    return [
        r.getMessage() for r in caplog.records if r.name == "service.protocol.zenoh_file" and r.levelno == logging.INFO
    ]


def _get(conf, key):
    return json.loads(conf.get_json(key))


def test_a_file_that_sets_nothing_listens_on_the_roles_default_and_does_not_scout(tmp_path, caplog):
    path = _file(tmp_path, "{}")
    caplog.set_level(logging.INFO, logger="service.protocol.zenoh_file")
    conf = make_config(config_file=path, listen=[DEFAULT_ENDPOINT])  # continuum serve's default
    assert _get(conf, "listen/endpoints") == [DEFAULT_ENDPOINT]
    assert _get(conf, "scouting/multicast/enabled") is False
    assert _get(conf, "transport/link/tx/queue/size/real_time") == 16
    assert _get(make_config(), "transport/link/tx/queue/size/real_time") == 16  # and without a file
    assert _added(caplog) == [
        f"zenoh configuration {path} does not set listen/endpoints: added {json.dumps([DEFAULT_ENDPOINT])} "
        "(zenoh's default listens on every interface)",
        f"zenoh configuration {path} does not set scouting/multicast/enabled: added false "
        "(zenoh's default scouts by multicast on the local network)",
        f"zenoh configuration {path} does not set transport/link/tx/queue/size/real_time: added 16 "
        "(zenoh's default of 2 drops setpoints on a loaded machine)",
    ]
    caplog.clear()
    conf = make_config(config_file=path)  # a client role: nowhere
    assert _get(conf, "listen/endpoints") == []
    assert len(_added(caplog)) == 3 and "listen/endpoints: added []" in _added(caplog)[0]


def test_what_the_file_sets_is_kept(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="service.protocol.zenoh_file")
    path = _file(
        tmp_path,
        """// a comment, unquoted keys and a trailing comma: JSON5
        {listen: {endpoints: ["tcp/127.0.0.1:0"]}, scouting: {multicast: {enabled: true}},
         transport: {link: {tx: {queue: {size: {real_time: 3}}}}},}""",
    )
    conf = make_config(config_file=path, listen=[DEFAULT_ENDPOINT])
    assert _get(conf, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert _get(conf, "scouting/multicast/enabled") is True
    assert _get(conf, "transport/link/tx/queue/size/real_time") == 3
    # Per-mode endpoints are the file's too, even without the peer's (a peer then listens nowhere).
    path = _file(
        tmp_path,
        '{listen: {endpoints: {router: ["tcp/127.0.0.1:0"]}}, scouting: {multicast: {enabled: false}}, '
        "transport: {link: {tx: {queue: {size: {real_time: 16}}}}}}",
    )
    conf = make_config(config_file=path, listen=[DEFAULT_ENDPOINT])
    assert _get(conf, "listen/endpoints") == {"router": ["tcp/127.0.0.1:0"]}
    assert _added(caplog) == []


def test_the_mode_is_the_files_or_the_roles(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="service.protocol.zenoh_file")
    path = _file(tmp_path, "{scouting: {multicast: {enabled: false}}}")
    conf = make_config(config_file=path, listen=[DEFAULT_ENDPOINT], mode="router")  # continuum router
    assert _get(conf, "mode") == "router" and _get(conf, "listen/endpoints") == [DEFAULT_ENDPOINT]
    assert [m.split(": added ")[1] for m in _added(caplog)] == [
        '"router" (zenoh\'s default is peer)',
        f"{json.dumps([DEFAULT_ENDPOINT])} (zenoh's default listens on every interface)",
        "16 (zenoh's default of 2 drops setpoints on a loaded machine)",
    ]
    caplog.clear()
    # A client listens nowhere by zenoh's own default: nothing to add.
    path = _file(tmp_path, '{mode: "client", scouting: {multicast: {enabled: false}}}')
    conf = make_config(config_file=path, listen=[DEFAULT_ENDPOINT], mode="router")
    assert _get(conf, "mode") == "client" and len(_added(caplog)) == 1 and "real_time: added 16" in _added(caplog)[0]


def test_the_shipped_secure_files_leave_nothing_to_the_defaults(caplog):
    caplog.set_level(logging.INFO, logger="service.protocol.zenoh_file")
    files = sorted(SECURE.glob("*.json5"))
    assert [f.name for f in files] == [
        "controller.json5",
        "mapper.json5",
        "operator.json5",
        "service.json5",
        "viewer.json5",
    ]
    for file in files:
        conf = make_config(config_file=str(file), listen=[DEFAULT_ENDPOINT])
        assert _get(conf, "transport/link/protocols") == ["tls"]
        assert _get(conf, "transport/link/tls/enable_mtls") is True
    assert _added(caplog) == []


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("zenoh.yaml", "mode: peer\n", "must be JSON5"),
        ("zenoh.json5", "{listen: ", "cannot read zenoh configuration"),
        ("zenoh.json5", "{lisen: {}}", "unknown field"),
        ("zenoh.json5", '{listen: {endpoints: "tcp/127.0.0.1:0"}}', "cannot read zenoh configuration"),
        ("zenoh.json", "[]", "a zenoh configuration is a JSON5 object, got list"),
    ],
)
def test_a_bad_file_is_invalid_input_naming_it(tmp_path, name, text, message):
    path = _file(tmp_path, text, name)
    with pytest.raises(InvalidInputError, match=message) as caught:
        make_config(config_file=path)
    assert str(caught.value).startswith(f"{path}: ")


def test_a_missing_file_is_invalid_input_naming_it():
    with pytest.raises(InvalidInputError) as caught:
        make_config(config_file="/nonexistent.json5")
    assert str(caught.value).startswith("/nonexistent.json5: cannot read zenoh configuration")


@pytest.mark.parametrize(
    "argv",
    [
        ["serve", "--listen", "tcp/127.0.0.1:7448"],
        ["controller-sim", "--connect", "tcp/127.0.0.1:7448"],
        ["request", "status", "--mode", "client"],
        ["router", "--listen", "tcp/127.0.0.1:7448"],
    ],
)
def test_the_command_line_takes_the_file_or_the_endpoints_not_both(tmp_path, capsys, argv):
    path = _file(tmp_path, "{}")
    assert main([*argv, "--zenoh-config", path]) == 2
    flag = next(a for a in argv if a.startswith("--"))
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"error: {flag}: not with --zenoh-config; set it in the file {path}" in err


def test_the_command_line_gives_a_file_the_commands_own_listen_default(tmp_path, monkeypatch):
    from service.cli import network as commands
    from service.cli.main import build_parser

    opened = []
    monkeypatch.setattr(commands, "open_session", opened.append)
    path = _file(tmp_path, "{}")
    for argv, listen in ((["serve"], [DEFAULT_ENDPOINT]), (["controller-sim"], []), (["request", "status"], [])):
        commands.session_from(build_parser().parse_args([*argv, "--zenoh-config", path]))
        assert _get(opened[-1], "listen/endpoints") == listen, argv
        assert _get(opened[-1], "connect/endpoints") == [] and _get(opened[-1], "mode") is None
