"""Prototype of a scripted expert for Franka Kitchen (FrankaKitchen-v1, issue 25), in Python.

NOT used by uapa; the exploration a Rust expert will be ported from, committed so its
findings survive. Run from the repository root with the manipulation venv:

    .deps/venv-manip/bin/python scripts/prototypes/kitchen_expert.py 0,1,2 [v]

(seeds; `v` prints the state every 10 steps). Tasks as the worker's (`microwave`,
`kettle`, `light switch`, `slide cabinet`), horizon 280, the env counting a task once its
elements come within 0.3 of the goal (in any order; a counted task stays counted).

How it works: damped least squares (lambda 0.05) on `mj_jacSite` of site `end_effector`
from the observation's joint positions (obs[0:9]) on a scratch MjData, position and
orientation, joints within 0.03 of a limit dropped from the solve, a weak null-space pull
to mid-range; the action is a joint velocity (qpos target = qpos + 2 a dt, dt 0.08), sent
at 2x the wanted step because the position servo realises about half. Fingers: a positive
action OPENS (finger qpos 0.04 is open). Observation: robot qpos 0:9, qvel 9:18, object
qpos 18:39 (microwave hinge obs[31], light switch obs[26:28], slide obs[28], kettle
position obs[32:35] and quaternion obs[35:39]), object qvel 39:59.

Measured 2026-12-21 (noiseless):
- Microwave (hinge at (-1.128, 0.455), handle capsule r 2 cm vertical at (-0.642, 0.493,
  1.792)): approach 15 cm in front, close on the handle with the reset orientation
  (gripper pointing +y, fingers closing along x), pull along the arc 0.25 rad ahead of the
  live angle: open past -0.45 by step ~50 on every seed tried.
- Light switch (hinge at (-0.4, 0.691, 2.28)) pushed in -x from (-0.30, 0.61, 2.28) with
  closed fingers, slide cabinet handle (x -0.108, y 0.607, z 2.6) pushed in +x: with the
  kettle skipped (`SKIP=kettle`) microwave + light + slide succeed on 10 of 10 seeds
  (0-9) within the 280 steps (at VMAX 0.03 and at the default 0.08).
- Kettle (0.88 kg, handle a capsule along x at z 1.878): pushing it in +y from behind
  fails (the arm reaches y ~0.35 at z 1.67 only, joint 2 pinned at its -1.76 limit, and
  the kettle yaws ~24 deg); a grasp of the handle with the hand ROLLED 90 deg about its
  approach axis (fingers closing vertically, the trick of `transport_handover.py`: the
  free pivot is then vertical) lifts it 3 cm, carries it at 3 cm a step to (-0.234, 0.75)
  and sets it down: counted on 10 of 10 seeds (0-9). The roll direction matters (the other one
  runs joint 7 into its limit), and the wrist must be brought back to the reset joint
  posture (joint-space homing) before and after the kettle, with the gripper released and
  retreated 15 cm first. The carried kettle still yaws in the grasp (~15-35 deg at faster
  carries).
- All four in one episode (defaults): microwave, kettle and light switch by step ~250 on
  10 of 10 seeds (0-9); the slide cabinet then runs out of time (needs ~50 steps, ~30
  left): 3 of 4 tasks (p3) everywhere, p4 nowhere. The kettle costs ~120 steps (approach,
  carry, release, two homings); faster carries (KV 0.04) lose the kettle on some seeds.
- The expert keeps state (waypoint index, finished tasks): the Rust experts are stateless
  (the action from the observation alone), so a port has to derive the phase from the
  observation (finished tasks from the object joints, with a margin so a released object
  stays counted) and needs the end-effector kinematics in Rust (the MuJoCo model or the
  Panda's kinematic chain plus the base pose, link0 at (0, 0, 1.8) turned 90 deg about z).
Knobs (environment): VMAX (m a step), KV (kettle carry), HG (homing gain), ORDER, SKIP,
MARGIN, KLIFT, KY, KROLL, HOME_ALL, NULL, K, TRACE.
"""
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "core", "python"))
import numpy as np, mujoco, env_worker as w
e=w.make("kitchen",280); e.spec(); env=e.env; m=env.model; d=env.data
SID=lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n)
EE=SID("end_effector")
# a scratch data for kinematics from the observation (as the Rust side would do)
kd=mujoco.MjData(m)
def kin(obs):
    kd.qpos[:]=d.qpos  # objects: in Rust from obs[18:39]
    kd.qpos[:9]=obs[:9]
    mujoco.mj_kinematics(m,kd); mujoco.mj_comPos(m,kd)
    jp=np.zeros((3,m.nv)); jr=np.zeros((3,m.nv)); mujoco.mj_jacSite(m,kd,jp,jr,EE)
    return kd.site_xpos[EE].copy(), kd.site_xmat[EE].reshape(3,3).copy(), jp[:,:7], jr[:,:7]
def rotvec(R):
    c=max(-1,min(1,(np.trace(R)-1)/2)); th=math.acos(c)
    if th<1e-6: return np.zeros(3)
    v=np.array([R[2,1]-R[1,2],R[0,2]-R[2,0],R[1,0]-R[0,1]]); n=np.linalg.norm(v)
    return th*v/n if n>1e-9 else np.zeros(3)
LAM=0.05; NULL=float(os.environ.get("NULL","0.02")); K=float(os.environ.get("K","1.0")); VMAX=float(os.environ.get("VMAX","0.08"))
def servo(obs, target, Rt=None, grip=1.0, vmax=None):
    vmax=vmax or VMAX
    p,R,jp,jr=kin(obs)
    dp=target-p; n=np.linalg.norm(dp)
    if n>vmax: dp=dp*vmax/n
    if Rt is None: J=jp; err=dp
    else:
        J=np.vstack([jp,jr]); err=np.concatenate([dp, 0.5*rotvec(Rt@R.T)])
    # joints at a limit are dropped from the solve
    lo=m.jnt_range[:7,0]; hi=m.jnt_range[:7,1]; q=obs[:7]
    free=np.array([not ((q[i]<lo[i]+0.03 and True) or (q[i]>hi[i]-0.03)) for i in range(7)])
    Jf=J[:,free]
    Jp=Jf.T@np.linalg.inv(Jf@Jf.T+LAM**2*np.eye(J.shape[0]))
    dq=np.zeros(7); dq[free]=Jp@err
    # secondary task: drift towards the middle of each joint's range in the solve's nullspace
    mid=(lo+hi)/2; span=(hi-lo)/2
    dn=NULL*(mid-q)/span**2
    N=np.eye(int(free.sum()))-Jp@Jf
    dq[free]+=N@dn[free]
    a=np.zeros(9); a[:7]=np.clip(2*K*dq/0.16,-1,1)
    # gripper: position actuators 0..0.04: action maps to a velocity too
    a[7:]=-grip  # finger qpos 0.04 is open: a positive action opens
    return a, p
MW,LS,SC=31,26,28; KT=slice(32,35)
# The env counts a task once its elements come within 0.3 of the goal; the expert works on
# until a tighter margin (M) so a released object stays counted.
M=float(os.environ.get("MARGIN","0.1"))
def done_flags(o, m=M):
    return dict(microwave=o[MW]<-0.45-m, kettle=np.linalg.norm(o[32:39]-np.array([-0.23,0.75,1.62,0.99,0,0,-0.06]))<0.3-m,
                light=np.linalg.norm(o[26:28]-np.array([-0.69,-0.05]))<0.3-m, slide=o[SC]>0.07+m)
def plan(o, st, p):
    """waypoint list per task; st: dict phase state. returns (target, grip)"""
    # Hysteresis without memory: the task whose object the hand is at works to the tighter
    # margin, the others count as done at the env's own threshold.
    f=done_flags(o)
    if 'done' not in st: st['done']=set()
    for t_ in st['done']: f[t_]=True   # sticky, as the env's count is
    skip=os.environ.get('SKIP','').split(',')
    for t_ in skip:
        if t_: f[t_]=True
    order=os.environ.get('ORDER','microwave,kettle,light,slide').split(',')
    task=next((t_ for t_ in order if not f[t_]),'done')
    if task!=st.get('task'):
        if st.get('task') not in (None,'done'): st['done'].add(st['task'])
        if os.environ.get('TRACE'): print('  switch', st.get('task'), '->', task, 'at', st.get('k'))
        st['home']= st.get('task') is not None and task!='done' and os.environ.get('HOME_ALL','0')=='1' or (st.get('task') is not None and (task=='kettle' or st.get('task')=='kettle'))
        st['after_kettle']= st.get('task')=='kettle'
        st['task']=task; st['i']=0
    if task=='microwave':
        h=np.array([-0.642,0.493,1.792]); hinge=np.array([-1.128,0.455]); ang=o[MW]
        r=np.hypot(*(h[:2]-hinge)); a0=math.atan2(h[1]-hinge[1],h[0]-hinge[0])
        # live handle position on the arc
        hp=np.array([hinge[0]+r*math.cos(a0+ang), hinge[1]+r*math.sin(a0+ang), h[2]])
        wps=[(hp+np.array([0,-0.15,0]),-1),(hp+np.array([0,-0.0,0]),-1),(hp,1)]
        if st['i']<len(wps):
            t,g=wps[st['i']]
            if np.linalg.norm(t-p)<0.015: st['i']+=1; st['n']=0
            return t,g
        # pull along the arc: target angle a bit beyond
        st['n']=st.get('n',0)+1
        if st['n']<8: return hp,1
        tgt=ang-0.25
        return np.array([hinge[0]+r*math.cos(a0+tgt), hinge[1]+r*math.sin(a0+tgt), h[2]]),1
    if task=='kettle':
        k=o[32:35]; hz=1.62+0.259; hx=k[0]-0.004; hy=k[1]-0.002
        H=np.array([hx,hy,hz]); lift=float(os.environ.get('KLIFT','0.03')); ygoal=float(os.environ.get('KY','0.75'))
        wps=[(np.array([p[0],min(p[1],0.15),max(p[2],hz)]),-1),(H+np.array([0,-0.15,0]),-1),(H+np.array([0,-0.01,0]),-1),('close',1),
             (H+np.array([0,-0.01,lift]),1),(np.array([-0.234,ygoal,hz+lift]),1),(np.array([-0.234,ygoal,hz]),1),('open',-1),(np.array([-0.234,0.2,hz]),-1)]
        st['rot']='kettle'
        while st['i']<len(wps):
            t,g=wps[st['i']]
            if isinstance(t,str):
                st['n']=st.get('n',0)+1
                if st['n']>=10: st['i']+=1; st['n']=0; continue
                return p,g
            if st['i']==4:
                # lift from where the grasp closed (the live handle moves with the hand)
                if 'lift_at' not in st: st['lift_at']=np.array([p[0],p[1],hz+lift])
                t=st['lift_at']
            if np.linalg.norm(t-p)<0.015: st['i']+=1; continue
            return t,g
        return p,-1
    if task=='light':
        if st['i']==0 and not st.get('after_kettle'): st['i']=2
        if st['i']==0:
            st['n']=st.get('n',0)+1
            if st['n']<8: return p,-1   # let go of whatever the last task held
            st['i']=1; st['n']=0; st['back']=p+np.array([0,-0.15,0.0])
        if st['i']==1:
            if np.linalg.norm(st['back']-p)<0.02: st['i']=2
            return st['back'],-1
        wps=[None,None,(np.array([-0.30,0.3,2.28]),1),(np.array([-0.30,0.3,2.28]),1),(np.array([-0.30,0.61,2.28]),1)]
        if st['i']<len(wps):
            t,g=wps[st['i']]
            if np.linalg.norm(t-p)<0.02: st['i']+=1
            return t,g
        return np.array([-0.48,0.63,2.28]),1
    if task=='slide':
        wps=[(np.array([p[0],0.35,p[2]]),1),(np.array([-0.20,0.35,2.6]),1),(np.array([-0.20,0.60,2.6]),1)]
        if st['i']<len(wps):
            t,g=wps[st['i']]
            if np.linalg.norm(t-p)<0.02: st['i']+=1
            return t,g
        return np.array([0.10,0.60,2.6]),1
    return p,1
seeds=[int(x) for x in sys.argv[1].split(',')]; verbose=len(sys.argv)>2
for sd in seeds:
    o=e.reset(sd); st={}; p0,R0,_,_=kin(o); comp=[]; q_home=o[:7].copy()
    for k in range(280):
        p=kin(o)[0]; st['k']=k
        t,g=plan(o,st,p)
        if st.get('home') and not (st['task']=='light' and st['i']<2 and st.get('after_kettle')):
            dq=q_home-o[:7]
            if np.abs(dq).max()<0.08:
                st['home']=False
                if os.environ.get('TRACE'): print('  home at', k)
            else:
                a=np.zeros(9); a[:7]=np.clip(2*float(os.environ.get("HG","0.5"))*dq/0.16,-1,1); a[7:]=1.0
                o,r,term,n=e.step(a)
                if term: break
                continue
        Rk=(np.array([[0,0,-1.0],[0,1.0,0],[1.0,0,0]]) if os.environ.get("KROLL","-")=="-" else np.array([[0,0,1.0],[0,1.0,0],[-1.0,0,0]]))@R0  # 90 deg about world y: fingers close vertically
        a,_=servo(o,t,Rk if (st.get('task')=='kettle' or (st.get('task')=='light' and st.get('i',0)<2 and st.get('after_kettle'))) else R0,g, vmax=float(os.environ.get('KV','0.03')) if (st.get('task')=='kettle' and st.get('i',0) in (4,5,6)) else None)
        o,r,term,n=e.step(a)
        if verbose and k%10==0: print(k, np.round(o[:7],2), np.round(o[35:39],2), st.get('task'), st.get('i'), np.round(p,3), np.round(t,3), "mw %.2f ls %.2f sc %.2f"%(o[MW],o[LS],o[SC]), np.round(o[32:35],3), n)
        if term: break
    print("seed",sd,"completed",n,"flags",done_flags(o,0), "steps",k)
