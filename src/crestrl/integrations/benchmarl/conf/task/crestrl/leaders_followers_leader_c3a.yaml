# crestrl's leaders_followers_leader_c3a: paper 3.3 with followers sensing leader-made C3a
# only (a declared option outside the paper, docs/model/collective.md 2.10). Groups 'leader' and 'follower'.
# The keys are crestrl.integrations.benchmarl.TaskConfig; the rewards are the env's own
# (R = w_l R_local + (1 - w_l) R_step, summed over the held world steps).
defaults:
  - crestrl_leaders_followers_leader_c3a_config
  - _self_

# The crestrl scenario: a bundled name or a TOML path
scenario: leaders_followers_leader_c3a
# World steps before an episode is truncated (the scenario's own cap is for evaluation;
# crestrl's trainer and the baselines train on 600)
max_steps: 600
# 'direction': a 2-D vector, no wrap at psi = 0 / 2 pi; 'angle': the paper's psi = pi (a + 1)
action: direction
# World steps each decision is held for, rewards summed (1 is the paper); one BenchMARL frame
# is one decision
action_repeat: 10
# false: an arrived agent is masked out (mask False, done keys True, reward 0) until the
# episode ends; true: it stays live with reward 0 and its arrival observation (black death)
keep_arrived: false
# Multiplies the paper's reward (1 is the paper; the progress term below is not scaled)
reward_scale: 1.0
# k > 0 adds k x (distance to arrival before - after, box units) to each decision's reward: a
# shaping term outside the paper (crestrl.integrations.benchmarl.ProgressReward); 0 = the paper
progress_reward: 0.0
# Further crestrl config overrides, section.key=value (as crestrl --set)
overrides: []
