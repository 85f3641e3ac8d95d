import numpy as np
import pytest
from conftest import SECOND, RecordingWriter, chunk, play_trial

import pwf


def test_naming_the_first_file_reads_the_splits_after_it(split_recording):
    recording = pwf.Recording(split_recording)
    assert [f.name for f in recording.files] == ["run.mcap", "run-001.mcap"]
    assert recording.topics["pwf/lab1/arm/state"] == {"schema": "pwf.ArmState/1", "messages": 20}
    assert list(recording.manifests) == ["conductor"]


def test_trials_carry_their_labels_and_their_actions(split_recording):
    trials = pwf.Recording(split_recording).trials()
    assert [(t.id, t.labels["food"]) for t in trials] == [("apple/s01/t0", "apple"), ("carrot/s01/t0", "carrot")]
    assert trials[1].start_ns == 200 * SECOND and trials[1].end_ns == 200 * SECOND + 2_001
    assert trials[0].actions == {"push": (100 * SECOND + 1, 100 * SECOND + 2_000)}
    table = pwf.Recording(split_recording).trial_table()
    assert table["hardness"].tolist() == ["hard", "hard"]


def test_each_trial_comes_with_its_arm_states_and_sound(split_recording):
    trials = list(pwf.Recording(split_recording).iter_trials())
    assert len(trials) == 2
    arm = trials[1].arm()
    assert len(arm) == 10 and arm["t_ns"].is_monotonic_increasing
    assert arm["ee_position_m_2"].iloc[-1] == pytest.approx(0.091)
    assert [c for c in arm.columns if c.startswith("wrench_")] == [f"wrench_{i}" for i in range(6)]
    sound = trials[0].audio("pwf/lab1/mic-board/audio")
    assert sound.samples.shape == (40, 1) and sound.samples.dtype == np.float32
    assert sound.gaps == 0 and sound.sample_rate_hz == 1000
    assert sound.samples[10:20, 0] == pytest.approx([0.1] * 10)


def test_aligned_times_move_each_agent_onto_the_recorder_clock(split_recording):
    recording = pwf.Recording(split_recording)
    stamped = recording.samples("pwf/lab1/arm/state")[0].t_ns
    aligned = recording.samples("pwf/lab1/arm/state", aligned=True)[0].t_ns
    assert stamped - aligned == SECOND
    # The events' publisher, from its manifest, was never measured: as stamped.
    assert recording.trials(aligned=True)[0].start_ns == 100 * SECOND


def test_missing_frames_between_chunks_are_counted_not_invented():
    samples = [pwf.Sample(0, 0, chunk(0, [0.5] * 4)), pwf.Sample(1, 9, chunk(6, [0.25] * 4))]
    sound = pwf.audio(samples)
    assert sound.gaps == 2 and sound.samples.shape == (8, 1)


def test_images_decode_to_arrays():
    rgb = {"width": 2, "height": 1, "encoding": "rgb8", "frame_id": "c", "data": bytes(range(6))}
    assert pwf.image(rgb).tolist() == [[[0, 1, 2], [3, 4, 5]]]
    depth = {"width": 1, "height": 2, "encoding": "mono16", "frame_id": "d", "data": b"\x01\x02\x03\x04"}
    assert pwf.image(depth).tolist() == [[0x0201], [0x0403]]
    with pytest.raises(pwf.PwfError, match="image encoding 'bgr8'"):
        pwf.image({**rgb, "encoding": "bgr8"})


def test_bad_recordings_are_one_line_errors(tmp_path):
    with pytest.raises(pwf.PwfError, match="no such recording"):
        pwf.Recording(tmp_path / "absent.mcap")
    writer = RecordingWriter(tmp_path / "cut.mcap")
    play_trial(writer, "apple/s01/t0", "apple", SECOND)
    writer.close()
    whole = (tmp_path / "cut.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(whole[: len(whole) // 2])
    with pytest.raises(pwf.PwfError, match="cut.mcap: ") as refused:
        pwf.Recording(tmp_path / "cut.mcap")
    assert "\n" not in str(refused.value)


def test_asking_for_a_topic_the_recording_lacks_names_what_it_has(split_recording):
    with pytest.raises(pwf.PwfError, match="no topic 'pwf/lab1/nothing'; it has"):
        pwf.Recording(split_recording).messages(["pwf/lab1/nothing"])


def test_a_trial_dataset_serves_each_trial_as_arrays(split_recording):
    dataset = pwf.TrialDataset(split_recording)
    assert len(dataset) == 2
    item = dataset[1]
    assert item["labels"]["food"] == "carrot"
    assert item["arm"]["pwf/lab1/arm/state"].shape == (10, len(dataset.arm_columns))
    assert item["audio"]["pwf/lab1/mic-board/audio"].shape == (40, 1)
    assert pwf.TrialDataset(split_recording, transform=lambda i: i["id"])[0] == "apple/s01/t0"


def test_a_sample_recorded_long_after_its_trial_was_handed_out_is_an_error(tmp_path):
    writer = RecordingWriter(tmp_path / "late.mcap")
    play_trial(writer, "apple/s01/t0", "apple", 100 * SECOND)
    play_trial(writer, "apple/s01/t1", "apple", 200 * SECOND)
    # A state of the first trial, recovered only after the second trial.
    writer.put("pwf/lab1/arm/state", "pwf.ArmState/1", 100 * SECOND + 50, {"late": True}, log_time=300 * SECOND)
    writer.close()
    trials = pwf.Recording(tmp_path / "late.mcap").iter_trials()
    assert next(trials).trial.id == "apple/s01/t0"
    with pytest.raises(pwf.PwfError, match="captured in trial apple/s01/t0 but recorded"):
        list(trials)


def test_a_sample_recovered_soon_after_joins_its_trial(tmp_path):
    writer = RecordingWriter(tmp_path / "soon.mcap")
    play_trial(writer, "apple/s01/t0", "apple", 100 * SECOND)
    play_trial(writer, "apple/s01/t1", "apple", 110 * SECOND)
    writer.put("pwf/lab1/arm/state", "pwf.ArmState/1", 100 * SECOND + 50, {"late": True}, log_time=120 * SECOND)
    writer.close()
    first, second = pwf.Recording(tmp_path / "soon.mcap").iter_trials()
    assert len(first.samples["pwf/lab1/arm/state"]) == 11 and len(second.samples["pwf/lab1/arm/state"]) == 10
