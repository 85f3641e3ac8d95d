import pytest

import pwf
from pwf.connect import agent_name_from_env


def test_the_rig_file_hands_its_connection_over_in_the_environment():
    env = {"PWF_RIG": "lab2", "PWF_MODE": "client", "PWF_CONNECT": "tcp/127.0.0.1:7447,tcp/127.0.0.1:7448", "PWF_AGENT": "ft"}
    connection = pwf.Connection.from_env(env)
    assert connection == pwf.Connection(rig="lab2", mode="client", connect=["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448"])
    assert agent_name_from_env("force-torque", env) == "ft"
    assert agent_name_from_env("force-torque", {}) == "force-torque"
    assert pwf.Connection.from_env({}) == pwf.Connection()


def test_a_bad_connection_is_one_line():
    with pytest.raises(pwf.PwfError, match="PWF_MODE='server' is not peer, client or router"):
        pwf.Connection.from_env({"PWF_MODE": "server"})
    with pytest.raises(pwf.PwfError, match="invalid rig name 'Lab 1'"):
        pwf.Connection(rig="Lab 1")
    with pytest.raises(pwf.PwfError, match="reading Zenoh config /nonexistent.json5"):
        pwf.Connection(config="/nonexistent.json5").zenoh_config()


def test_cfg_entries_come_from_the_environment_and_reach_the_zenoh_config():
    env = {"PWF_CFG": "transport/unicast/max_links:3\nscouting/gossip/enabled: false\n"}
    connection = pwf.Connection.from_env(env)
    assert connection.cfg == ["transport/unicast/max_links:3", "scouting/gossip/enabled: false"]
    config = connection.zenoh_config()
    assert config.get_json("transport/unicast/max_links") == "3"
    assert config.get_json("scouting/gossip/enabled") == "false"
    with pytest.raises(pwf.PwfError, match="--cfg 'nothing' is not of the form KEY:VALUE"):
        pwf.Connection(cfg=["nothing"])
    with pytest.raises(pwf.PwfError, match="Zenoh config transport/unicast/max_links = many"):
        pwf.Connection(cfg=["transport/unicast/max_links:many"]).zenoh_config()
